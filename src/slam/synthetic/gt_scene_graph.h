#pragma once

// The ground-truth scene graph of a synthetic drive (`mcoo synth --gt-map`):
// the town's roads and objects, the drive's keyframes with their exact poses,
// what each keyframe sees, and surface points ray cast through the rig, as
// the SceneGraph that SLAM would ideally build (see docs/synthetic.md).

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "graph/scene/scene_graph.h"
#include "graph/store/map_store.h"
#include "slam/rig/rig.h"
#include "slam/synthetic/drive.h"
#include "slam/synthetic/synthetic_math.h"
#include "slam/synthetic/world.h"

namespace mcoo::synthetic {

// The name of the synthetic embedding model ("mcoo-synthetic-class-v1").
extern const char* const kSyntheticEmbeddingModelName;

// The synthetic embedding model of a dimension.
EmbeddingModel SyntheticEmbeddingModel(int dimension);

// The unit prototype vector of an object class in the synthetic embedding
// model: the world has no image encoder, so object embeddings are drawn
// around these. A prototype is normalize(g + c), where c is a random unit
// direction seeded by the class name and g one seeded by the class's group
// (vehicles: car, truck, bus; two-wheelers: bicycle, motorcycle; plants:
// tree, potted plant; street furniture: bench, trash bin, mailbox, fire
// hydrant, bollard; traffic fixtures: traffic cone, traffic sign, street
// lamp), so classes of one group have cosine ~0.5 and others ~0. Any other
// name is its own group (cosine ~0 to all). Independent of any world seed:
// every map of this model shares the prototypes, so this is the query vector
// for "find the cars". Throws InputError for a dimension outside [1, 65536].
std::vector<float> SyntheticClassEmbedding(std::string_view class_name, int dimension);

// The embedding of one object instance: the class prototype plus isotropic
// Gaussian noise of total norm ~`spread`, L2-normalized (cosine to the
// prototype ~ 1 / sqrt(1 + spread^2)). Seeded by `seed` and `instance_id`.
std::vector<float> SyntheticInstanceEmbedding(std::string_view class_name, int64_t instance_id,
                                              uint64_t seed, int dimension, double spread);

// `base` plus isotropic Gaussian noise of total norm ~`spread` drawn from
// `random`, L2-normalized: what an instance is to its prototype, and a
// detection's view to its instance (the perception simulator).
std::vector<float> PerturbedEmbedding(const std::vector<float>& base, double spread,
                                      Random& random);

// The semantic label of a world surface at a ray hit: the object class for
// object parts, "building" for facades and roofs, "sidewalk" for the kerb
// and the paved band of a block, "grass" for the inside of blocks and the
// ground off the streets, "road" for the street surface.
std::string SurfaceLabel(const SyntheticWorld& world, const Hit& hit, const Eigen::Vector3f& point);

// When an object counts as seen by a camera of the rig.
struct ObjectVisibilityOptions {
  // The object's centre is at most this far from the body (metres).
  double max_range_m = 40.0;
  // The object's image is at least this large: the longest projected
  // ellipsoid axis, in pixels (a detector does not see smaller objects).
  double min_size_px = 8.0;
  // Part centres tested for a clear line of sight (evenly chosen, >= 1),
  // besides the ellipsoid centre.
  int max_samples = 8;

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// Indices of the rig cameras that see `object` from pose world_from_body:
// it is within range and large enough in the image, and its centre or a
// part centre projects into the image with the ray from the camera centre
// towards it first hitting the object itself (not occluded).
std::vector<int> CamerasSeeingObject(const SyntheticWorld& world, const Rig& rig,
                                     const Rigid3d& world_from_body, const WorldObject& object,
                                     const ObjectVisibilityOptions& options);

struct GtSceneGraphOptions {
  // The environment and session name; "" = "synth-seed<seed>".
  std::string session_name;
  // Where the sequence was written (the session's `sequence`).
  std::string sequence;
  // Rig preset name (the session's `rig`).
  std::string rig_name;
  // Seeds the node ids and the instance embeddings (the synth seed).
  uint64_t seed = 1;
  // Every N-th frame is a keyframe (frame 0 always is).
  int keyframe_every = 5;
  // Surface points ray cast per keyframe, at most (0 = no point chunks).
  int points_per_keyframe = 400;
  // Points farther than this from the camera are dropped (metres).
  double max_point_range_m = 60.0;
  // Embedding dimension of the synthetic class model (0 = no embeddings).
  int embedding_dimension = 512;
  // Instance noise around the class prototype (see SyntheticInstanceEmbedding).
  double embedding_spread = 0.35;
  // object_near_object edges join objects whose centres are closer than this.
  double near_object_radius_m = 10.0;
  // Covisibility edges join keyframes sharing at least this many objects.
  int min_shared_objects = 1;
  // Ground-truth loop edges: a keyframe that comes back within
  // loop_radius_m of a keyframe driven at least loop_min_separation_m of
  // path earlier gets a loop edge to the nearest such keyframe (0 = none).
  double loop_radius_m = 4.0;
  double loop_min_separation_m = 50.0;
  ObjectVisibilityOptions visibility;
  // Worker threads (0 = all hardware threads); results do not depend on it.
  int threads = 0;

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// Counts of what BuildGroundTruthSceneGraph made.
struct GtSceneGraphStats {
  size_t keyframes = 0;
  size_t objects = 0;
  size_t objects_seen = 0;  // objects with at least one observation along the drive
  size_t observations = 0;  // observation edges
  size_t loops = 0;         // loop edges
  size_t points = 0;
};

// Builds the ground-truth graph of a drive through `world` seen by `rig`:
//   environment (root) -> road segments, intersections, session;
//   road segment -> the objects placed along it (object_on_road edges too);
//   session -> keyframes (every keyframe_every-th frame, exact
//   map_from_body = world_from_body, odometry edges with the relative pose,
//   covisibility between keyframes seeing common objects, loop edges where
//   the drive revisits a place) -> one point chunk
//   each (surfaces hit by a sparse pixel grid of every camera, labelled by
//   SurfaceLabel); observation edges keyframe -> object for the objects
//   CamerasSeeingObject finds (weight = number of cameras); objects carry
//   observation counts and first/last seen times over all frames, the class
//   label with score 1 and a synthetic embedding. The map frame is the world
//   frame. Deterministic: the same inputs give the same graph and ids.
SceneGraph BuildGroundTruthSceneGraph(const SyntheticWorld& world, const Drive& drive,
                                      const Rig& rig, const GtSceneGraphOptions& options,
                                      GtSceneGraphStats* stats = nullptr);

// What WriteGroundTruthMap committed.
struct GtMapSummary {
  std::filesystem::path map_dir;
  MapVersion version = 0;
  size_t nodes = 0;
  size_t edges = 0;
  uint64_t bytes_on_disk = 0;
};

// Commits `graph` as one new version of the map in `map_dir` (created when
// absent or empty; an existing map gets a new version holding this graph,
// earlier versions stay readable), recorded as command "synth" with
// `session` as its session. Throws InputError when `map_dir` is not a map
// or cannot be opened for writing.
GtMapSummary WriteGroundTruthMap(const SceneGraph& graph, const std::filesystem::path& map_dir,
                                 const std::string& session, bool sync = true);

}  // namespace mcoo::synthetic
