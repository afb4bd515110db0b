#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "graph/geometry/rigid3.h"
#include "graph/scene/scene_types.h"
#include "graph/trajectory/trajectory_io.h"

namespace mcoo {

// Typed attributes, one struct per node type. Positions are in the map frame
// (metres); times are nanoseconds (TimestampNs).

// Root layer: the environment the map describes (one per map).
struct EnvironmentAttributes {
  // Human name of the map ("campus-north").
  std::string name;
  // Name of the map frame the coordinates are in (informational).
  std::string frame = "map";
};

// Root layer: one recording session (a `mcoo run` over one sequence).
struct SessionAttributes {
  // Human name, unique within a map ("drive-2024-05-01").
  std::string name;
  TimestampNs start_ns = 0;
  TimestampNs end_ns = 0;
  // Where the session came from (sequence folder or name).
  std::string sequence;
  // Rig description (rig file name or preset).
  std::string rig;
};

// Road layer: a stretch of road between two intersections.
struct RoadSegmentAttributes {
  // Centre line in the map frame, in driving order; at least one point.
  std::vector<Eigen::Vector3d> centerline;
  double width_m = 0.0;
  std::string name;
};

// Road layer: a place where road segments meet.
struct IntersectionAttributes {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double radius_m = 0.0;
  std::string name;
};

// Object layer: an object landmark, an ellipsoid (the dual quadric's primal
// form) with a class label.
struct ObjectAttributes {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  // Half lengths along the object's own x, y, z axes (metres, > 0).
  Eigen::Vector3d semi_axes = Eigen::Vector3d::Ones();
  // map_from_object: the object's axes in the map frame.
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  std::string label;
  // Confidence of `label` in [0, 1].
  double label_score = 0.0;
  int64_t observation_count = 0;
  TimestampNs first_seen_ns = 0;
  TimestampNs last_seen_ns = 0;
  // The session that created the object (a session node id, or 0).
  NodeId session = kInvalidNodeId;
};

// Point layer: an open-vocabulary 3D segment (a group of map points that
// belong together, with a fused mask feature as embedding).
struct SegmentAttributes {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  // Half size of the axis-aligned bounding box (metres, >= 0).
  Eigen::Vector3d half_extent = Eigen::Vector3d::Zero();
  // Best text label, when the perception stage gave one.
  std::string label;
  double label_score = 0.0;
  int64_t observation_count = 0;
  int64_t point_count = 0;
  NodeId session = kInvalidNodeId;
};

// Point layer: a keyframe of the pose graph.
struct KeyframeAttributes {
  // Pose of the rig body in the map frame.
  Rigid3d map_from_body;
  TimestampNs timestamp_ns = 0;
  NodeId session = kInvalidNodeId;
  // Frame number in the session's sequence (-1 when unknown).
  int64_t frame_index = -1;
};

// One map point inside a PointChunk.
struct MapPoint {
  // Position in the map frame.
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
  std::array<uint8_t, 3> rgb = {128, 128, 128};
  // Index into PointChunkAttributes::labels, or kNoLabel.
  uint16_t label = 0xFFFF;
  // The segment node the point belongs to, or 0.
  NodeId segment = kInvalidNodeId;

  static constexpr uint16_t kNoLabel = 0xFFFF;
};

// Point layer: the map points of one keyframe or one spatial tile. Points are
// stored in chunks (one record per chunk, binary encoded) because a map holds
// millions of them.
struct PointChunkAttributes {
  // The keyframe that observed the points (ray origin for free space), or 0
  // for a chunk that is a spatial tile.
  NodeId keyframe = kInvalidNodeId;
  // Tile coordinates when the chunk is a spatial tile (informational).
  std::optional<Eigen::Vector3i> tile;
  // Semantic label names referenced by MapPoint::label.
  std::vector<std::string> labels;
  std::vector<MapPoint> points;

  // The label name of a point, or "" when it has none.
  const std::string& LabelOf(const MapPoint& point) const;
  // Index of `name` in `labels`, appending it when absent.
  uint16_t LabelIndex(const std::string& name);
};

// One alternative per node type, in the order of the kNodeTypes table
// (environment, session, road_segment, intersection, object, segment,
// keyframe, point_chunk); Node::type() relies on that order.
using NodeAttributes = std::variant<EnvironmentAttributes, SessionAttributes, RoadSegmentAttributes,
                                    IntersectionAttributes, ObjectAttributes, SegmentAttributes,
                                    KeyframeAttributes, PointChunkAttributes>;

// A node of the scene graph. The type follows from the attributes held.
struct Node {
  NodeId id = kInvalidNodeId;
  NodeAttributes attributes;
  // Optional embedding (objects, segments, keyframe descriptors). Unit length
  // once the node is in a SceneGraph; empty when the node has none.
  std::vector<float> embedding;
  // Free-form attributes (null or a JSON object), kept as given.
  nlohmann::json metadata;

  Node() = default;
  Node(NodeId id_in, NodeAttributes attributes_in)
      : id(id_in), attributes(std::move(attributes_in)) {}

  NodeType type() const { return NodeTypeFromIndex(static_cast<int>(attributes.index())); }
  Layer layer() const { return LayerOf(type()); }

  template <typename T>
  const T& As() const {
    return std::get<T>(attributes);
  }
  template <typename T>
  T& As() {
    return std::get<T>(attributes);
  }
  template <typename T>
  bool Is() const {
    return std::holds_alternative<T>(attributes);
  }

  // A representative position (centre, pose translation, first road point,
  // centroid of a chunk), or nullopt for root nodes and empty chunks.
  std::optional<Eigen::Vector3d> Position() const;
};

// Identifies an edge: there is at most one edge of a type between two nodes.
struct EdgeKey {
  NodeId source = kInvalidNodeId;
  NodeId target = kInvalidNodeId;
  EdgeType type = EdgeType::kHierarchy;

  bool operator<(const EdgeKey& other) const {
    if (source != other.source) return source < other.source;
    if (target != other.target) return target < other.target;
    return type < other.type;
  }
  bool operator==(const EdgeKey& other) const {
    return source == other.source && target == other.target && type == other.type;
  }
  // "hierarchy 12 -> 34", for messages.
  std::string ToString() const;
};

// A typed relation between two nodes. Hierarchy edges point parent -> child.
// Undirected relations (covisibility, object_near_object) are normalized to
// source < target when added to a graph.
struct Edge {
  NodeId source = kInvalidNodeId;
  NodeId target = kInvalidNodeId;
  EdgeType type = EdgeType::kHierarchy;
  // Strength of the relation: shared points (covisibility), observations
  // (observation), distance in metres (object_near_object), 1 otherwise.
  double weight = 1.0;
  // Measured relative pose target_from_source (odometry, loop), if any.
  std::optional<Rigid3d> target_from_source;
  // Free-form attributes (null or a JSON object).
  nlohmann::json metadata;

  Edge() = default;
  Edge(NodeId source_in, NodeId target_in, EdgeType type_in, double weight_in = 1.0)
      : source(source_in), target(target_in), type(type_in), weight(weight_in) {}

  EdgeKey key() const { return {source, target, type}; }
};

// Makes stable node ids. The k-th id of a generator is P(seed + k * c) for a
// fixed odd c and a fixed bijection P of the 53-bit id space, so one
// generator never repeats an id, and two generators with random seeds (one
// per session) produce overlapping ids only when their seeds fall within
// n1 + n2 steps of each other: probability about (n1 + n2) / 2^53, 2e-10 for
// two sessions of a million nodes. SceneGraph::AddNode still refuses
// duplicates, so a merge can re-draw an id on such a collision.
class IdGenerator {
 public:
  // A generator seeded from std::random_device (for new sessions).
  IdGenerator();
  // A deterministic generator (tests, synthetic maps).
  explicit IdGenerator(uint64_t seed);

  // The next id, in [1, kMaxNodeId].
  NodeId Next();

 private:
  uint64_t seed_ = 0;
  uint64_t counter_ = 0;
};

}  // namespace mcoo
