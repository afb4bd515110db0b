#include "slam/synthetic/gt_scene_graph.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <system_error>
#include <utility>

#include <nlohmann/json.hpp>

#include "graph/util/error.h"
#include "slam/synthetic/parallel.h"
#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {

const char* const kSyntheticEmbeddingModelName = "mcoo-synthetic-class-v1";

namespace {

using Json = nlohmann::json;

// Grid rays cast per kept point: sky, invalid lens regions and far hits
// are dropped, the rest thinned evenly to the budget.
constexpr int kRayOversampling = 2;

// FNV-1a: a stable 64-bit hash of a name (std::hash is not stable across
// standard libraries, and prototypes must be the same everywhere).
uint64_t NameHash(std::string_view name) {
  uint64_t hash = 0xcbf29ce484222325ULL;
  for (const char c : name) {
    hash ^= static_cast<uint8_t>(c);
    hash *= 0x100000001b3ULL;
  }
  return hash;
}

// A direction uniform on the unit sphere (normalized Gaussian vector).
std::vector<double> RandomDirection(uint64_t seed, int dimension) {
  Random random(seed);
  std::vector<double> vector(static_cast<size_t>(dimension));
  double squared = 0.0;
  for (double& value : vector) {
    value = random.Normal();
    squared += value * value;
  }
  const double inverse = 1.0 / std::sqrt(std::max(squared, 1e-300));
  for (double& value : vector) value *= inverse;
  return vector;
}

std::vector<float> Normalized(const std::vector<double>& vector) {
  double squared = 0.0;
  for (const double value : vector) squared += value * value;
  const double inverse = 1.0 / std::sqrt(std::max(squared, 1e-300));
  std::vector<float> result(vector.size());
  for (size_t i = 0; i < vector.size(); ++i) result[i] = static_cast<float>(vector[i] * inverse);
  return result;
}

// The group of similar classes a class belongs to (its own name otherwise).
std::string_view ClassGroup(std::string_view name) {
  static const std::pair<const char*, const char*> kGroups[] = {
      {"car", "vehicle"},
      {"truck", "vehicle"},
      {"bus", "vehicle"},
      {"bicycle", "two-wheeler"},
      {"motorcycle", "two-wheeler"},
      {"tree", "plant"},
      {"potted plant", "plant"},
      {"bench", "street furniture"},
      {"trash bin", "street furniture"},
      {"mailbox", "street furniture"},
      {"fire hydrant", "street furniture"},
      {"bollard", "street furniture"},
      {"traffic cone", "traffic fixture"},
      {"traffic sign", "traffic fixture"},
      {"street lamp", "traffic fixture"},
  };
  for (const auto& [member, group] : kGroups) {
    if (name == member) return group;
  }
  return name;
}

void CheckDimension(int dimension) {
  if (dimension < 1 || dimension > 65536) {
    ThrowInputError("embedding dimension",
                    "must be in [1, 65536], got " + std::to_string(dimension));
  }
}

// Whether a ground point lies on a street or an intersection (as
// GroundAlbedo draws asphalt).
bool OnStreet(const RoadNetwork& roads, float x, float y) {
  const double hw = roads.half_width();
  const std::vector<double>& xs = roads.column_x();
  const std::vector<double>& ys = roads.row_y();
  const bool in_x = x >= xs.front() - hw && x <= xs.back() + hw;
  const bool in_y = y >= ys.front() - hw && y <= ys.back() + hw;
  for (const double column : xs) {
    if (std::abs(x - column) <= hw && in_y) return true;
  }
  for (const double row : ys) {
    if (std::abs(y - row) <= hw && in_x) return true;
  }
  return false;
}

Eigen::Vector3f ToFloat(const Eigen::Vector3d& v) { return v.cast<float>(); }

uint8_t ToByte(float linear) {
  const float clamped = std::clamp(linear, 0.0f, 1.0f);
  return static_cast<uint8_t>(std::lround(255.0f * std::pow(clamped, 1.0f / 2.2f)));
}

// The cameras that see `object`; stops at the first when `first_only`.
std::vector<int> VisibleCameras(const SyntheticWorld& world, const Rig& rig,
                                const Rigid3d& world_from_body, const WorldObject& object,
                                const ObjectVisibilityOptions& options, bool first_only) {
  std::vector<int> cameras;
  if ((object.center - world_from_body.translation).norm() > options.max_range_m) return cameras;
  if (object.primitive_count == 0) return cameras;
  const size_t sample_count =
      std::min(object.primitive_count, static_cast<size_t>(options.max_samples));
  const Eigen::Matrix3d world_from_object = object.rotation.toRotationMatrix();
  for (size_t c = 0; c < rig.size(); ++c) {
    const RigCamera& camera = rig.camera(c);
    const Rigid3d world_from_cam = world_from_body * camera.body_from_cam;
    const Rigid3d cam_from_world = world_from_cam.Inverse();
    const CameraModel& model = *camera.model;
    // Apparent size: the longest projected axis of the ellipsoid.
    double size_px = 0.0;
    for (int axis = 0; axis < 3; ++axis) {
      const Eigen::Vector3d offset = world_from_object.col(axis) * object.semi_axes[axis];
      const auto a = model.Project(cam_from_world * (object.center + offset));
      const auto b = model.Project(cam_from_world * (object.center - offset));
      if (a && b) size_px = std::max(size_px, (*a - *b).norm());
    }
    if (size_px < options.min_size_px) continue;
    const Eigen::Vector3f origin = ToFloat(world_from_cam.translation);
    // A part centre lies inside its part, so an unoccluded ray towards it
    // enters the object before reaching it; the ellipsoid centre may be in
    // empty space (a bicycle), so rays may go on through the object.
    const float beyond = 2.0f * static_cast<float>(object.semi_axes.maxCoeff());
    bool seen = false;
    for (size_t s = 0; s <= sample_count && !seen; ++s) {
      const Eigen::Vector3f sample =
          s == 0 ? ToFloat(object.center)
                 : world
                       .primitives()[object.first_primitive +
                                     (s - 1) * object.primitive_count / sample_count]
                       .center;
      if (!model.IsVisible(cam_from_world * sample.cast<double>())) continue;
      const Eigen::Vector3f towards = sample - origin;
      const float distance = towards.norm();
      if (distance < 1e-4f) continue;
      const Ray ray{origin, towards / distance};
      Hit hit;
      if (world.Intersect(ray, distance + beyond, &hit) && hit.primitive >= 0 &&
          world.primitives()[hit.primitive].object_id == object.id) {
        seen = true;
      }
    }
    if (!seen) continue;
    cameras.push_back(static_cast<int>(c));
    if (first_only) break;
  }
  return cameras;
}

// A sparse, keyframe-jittered pixel grid of one camera.
struct PixelGrid {
  int columns = 1;
  int rows = 1;
  int budget = 0;  // points kept from this camera at most
};

// The surface points one keyframe sees through every camera.
PointChunkAttributes CastKeyframePoints(const SyntheticWorld& world, const Rig& rig,
                                        const Rigid3d& world_from_body,
                                        const std::vector<PixelGrid>& grids, double max_range_m,
                                        uint64_t jitter_seed) {
  PointChunkAttributes chunk;
  Random jitter(jitter_seed);
  for (size_t c = 0; c < rig.size(); ++c) {
    const PixelGrid& grid = grids[c];
    if (grid.budget == 0) continue;
    const RigCamera& camera = rig.camera(c);
    const CameraModel& model = *camera.model;
    const Rigid3d world_from_cam = world_from_body * camera.body_from_cam;
    const Eigen::Vector3f origin = ToFloat(world_from_cam.translation);
    const Eigen::Matrix3f world_from_cam_rotation =
        world_from_cam.rotation.toRotationMatrix().cast<float>();
    const double offset_x = jitter.Uniform();
    const double offset_y = jitter.Uniform();
    struct Sample {
      Eigen::Vector3f position;
      Hit hit;
      float pixel_angle;
    };
    std::vector<Sample> hits;
    int hint = -1;
    for (int j = 0; j < grid.rows; ++j) {
      for (int i = 0; i < grid.columns; ++i) {
        const Eigen::Vector2d pixel((i + offset_x) * model.width() / grid.columns - 0.5,
                                    (j + offset_y) * model.height() / grid.rows - 0.5);
        const auto bearing = model.Unproject(pixel);
        if (!bearing) continue;
        const Eigen::Vector3f direction =
            (world_from_cam_rotation * bearing->cast<float>()).normalized();
        Hit hit;
        if (!world.Intersect({origin, direction}, static_cast<float>(max_range_m), &hit, hint)) {
          hint = -1;
          continue;
        }
        hint = hit.primitive;
        const auto next = model.Unproject(pixel + Eigen::Vector2d(1.0, 0.0));
        const float pixel_angle =
            next ? static_cast<float>(std::acos(std::clamp(next->dot(*bearing), -1.0, 1.0)))
                 : 1e-3f;
        hits.push_back({origin + hit.t * direction, hit, pixel_angle});
      }
    }
    // Thin evenly to the budget (the grid order spreads the kept points).
    const size_t keep = std::min(hits.size(), static_cast<size_t>(grid.budget));
    for (size_t k = 0; k < keep; ++k) {
      const Sample& sample = hits[k * hits.size() / keep];
      MapPoint point;
      point.position = sample.position;
      const Rgb albedo = world.Albedo(sample.hit, sample.hit.t * sample.pixel_angle);
      point.rgb = {ToByte(albedo[0]), ToByte(albedo[1]), ToByte(albedo[2])};
      point.label = chunk.LabelIndex(SurfaceLabel(world, sample.hit, sample.position));
      chunk.points.push_back(point);
    }
  }
  return chunk;
}

}  // namespace

EmbeddingModel SyntheticEmbeddingModel(int dimension) {
  CheckDimension(dimension);
  return {kSyntheticEmbeddingModelName, dimension};
}

std::vector<float> SyntheticClassEmbedding(std::string_view class_name, int dimension) {
  CheckDimension(dimension);
  const std::string_view group = ClassGroup(class_name);
  std::vector<double> prototype = RandomDirection(Mix64(NameHash(class_name), 0x636c617373ULL),
                                                  dimension);  // "class"
  if (group != class_name) {
    const std::vector<double> shared =
        RandomDirection(Mix64(NameHash(group), 0x67726f7570ULL), dimension);  // "group"
    for (size_t i = 0; i < prototype.size(); ++i) prototype[i] += shared[i];
  }
  return Normalized(prototype);
}

std::vector<float> SyntheticInstanceEmbedding(std::string_view class_name, int64_t instance_id,
                                              uint64_t seed, int dimension, double spread) {
  Random random(Mix64(Mix64(seed, 0x696e7374ULL), static_cast<uint64_t>(instance_id)));  // "inst"
  return PerturbedEmbedding(SyntheticClassEmbedding(class_name, dimension), spread, random);
}

std::vector<float> PerturbedEmbedding(const std::vector<float>& base, double spread,
                                      Random& random) {
  const double scale = spread / std::sqrt(static_cast<double>(std::max<size_t>(base.size(), 1)));
  std::vector<double> vector(base.begin(), base.end());
  for (double& value : vector) value += scale * random.Normal();
  return Normalized(vector);
}

std::string SurfaceLabel(const SyntheticWorld& world, const Hit& hit,
                         const Eigen::Vector3f& point) {
  if (hit.primitive < 0) return OnStreet(world.roads(), point.x(), point.y()) ? "road" : "grass";
  const Primitive& primitive = world.primitives().at(static_cast<size_t>(hit.primitive));
  if (primitive.object_id > 0) {
    const WorldObject* object = world.FindObject(primitive.object_id);
    return object != nullptr ? object->class_name : "object";
  }
  switch (primitive.material) {
    case Material::kFacade:
    case Material::kRoof:
      return "building";
    case Material::kPlatform: {
      if (hit.part != 4) return "sidewalk";  // the kerb face
      const Eigen::Vector3f& q = hit.local_point;
      const float edge =
          std::min(primitive.size.x() - std::abs(q.x()), primitive.size.y() - std::abs(q.y()));
      return edge < world.options().roads.sidewalk_width_m ? "sidewalk" : "grass";
    }
    default:
      return "structure";
  }
}

void ObjectVisibilityOptions::Check() const {
  if (!(max_range_m > 0.0 && max_range_m <= 10000.0)) {
    ThrowInputError("visibility.max_range_m", "must be in (0, 10000]");
  }
  if (!(min_size_px >= 0.0 && min_size_px <= 10000.0)) {
    ThrowInputError("visibility.min_size_px", "must be in [0, 10000]");
  }
  if (max_samples < 1 || max_samples > 1000) {
    ThrowInputError("visibility.max_samples", "must be in [1, 1000]");
  }
}

std::vector<int> CamerasSeeingObject(const SyntheticWorld& world, const Rig& rig,
                                     const Rigid3d& world_from_body, const WorldObject& object,
                                     const ObjectVisibilityOptions& options) {
  options.Check();
  return VisibleCameras(world, rig, world_from_body, object, options, /*first_only=*/false);
}

void GtSceneGraphOptions::Check() const {
  if (keyframe_every < 1 || keyframe_every > 100000) {
    ThrowInputError("keyframe_every", "must be in [1, 100000]");
  }
  if (points_per_keyframe < 0 || points_per_keyframe > 1000000) {
    ThrowInputError("points_per_keyframe", "must be in [0, 1000000]");
  }
  if (!(max_point_range_m > 0.0 && max_point_range_m <= 10000.0)) {
    ThrowInputError("max_point_range_m", "must be in (0, 10000]");
  }
  if (embedding_dimension < 0 || embedding_dimension > 65536) {
    ThrowInputError("embedding_dimension", "must be in [0, 65536] (0 = no embeddings)");
  }
  if (!(embedding_spread >= 0.0 && embedding_spread <= 100.0)) {
    ThrowInputError("embedding_spread", "must be in [0, 100]");
  }
  if (!(near_object_radius_m >= 0.0 && near_object_radius_m <= 1000.0)) {
    ThrowInputError("near_object_radius_m", "must be in [0, 1000]");
  }
  if (min_shared_objects < 1) ThrowInputError("min_shared_objects", "must be >= 1");
  if (!(loop_radius_m >= 0.0 && loop_radius_m <= 1000.0)) {
    ThrowInputError("loop_radius_m", "must be in [0, 1000] (0 = no loop edges)");
  }
  if (!(loop_min_separation_m >= 0.0)) ThrowInputError("loop_min_separation_m", "must be >= 0");
  if (threads < 0 || threads > 256) ThrowInputError("threads", "must be in [0, 256]");
  visibility.Check();
}

SceneGraph BuildGroundTruthSceneGraph(const SyntheticWorld& world, const Drive& drive,
                                      const Rig& rig, const GtSceneGraphOptions& options,
                                      GtSceneGraphStats* stats) {
  options.Check();
  if (drive.frames().empty()) ThrowInputError("drive", "has no frames");
  if (rig.empty()) ThrowInputError("rig", "has no cameras");
  const std::vector<DriveFrame>& frames = drive.frames();
  const std::vector<WorldObject>& objects = world.objects();
  const RoadNetwork& roads = world.roads();
  const int threads = WorkerCount(options.threads);
  const std::string name = options.session_name.empty()
                               ? "synth-seed" + std::to_string(options.seed)
                               : options.session_name;

  // Ids are drawn in a fixed order (environment, session, intersections,
  // roads, objects, then keyframes and chunks), so the town's node ids do
  // not depend on the keyframe options.
  IdGenerator ids(Mix64(options.seed, 0x67746d6170ULL));  // "gtmap"
  SceneGraph graph;
  if (options.embedding_dimension > 0) {
    graph.SetEmbeddingModel(SyntheticEmbeddingModel(options.embedding_dimension));
  }

  Node environment(ids.Next(), EnvironmentAttributes{name, "world"});
  environment.metadata = {{"generator", "mcoo synth --gt-map"},
                          {"seed", options.seed},
                          {"world_frame", "x east, y north, z up, metres; road surface at z = 0"},
                          {"ground_truth", true},
                          {"buildings", world.buildings().size()}};
  const NodeId environment_id = graph.AddNode(environment).id;

  SessionAttributes session;
  session.name = name;
  session.start_ns = frames.front().timestamp_ns;
  session.end_ns = frames.back().timestamp_ns;
  session.sequence = options.sequence;
  session.rig = options.rig_name;
  Node session_node(ids.Next(), session);
  Json cameras = Json::array();
  for (const RigCamera& camera : rig.cameras()) cameras.push_back(camera.name);
  session_node.metadata = {{"seed", options.seed},
                           {"frames", frames.size()},
                           {"rate_hz", drive.options().rate_hz},
                           {"keyframe_every", options.keyframe_every},
                           {"cameras", cameras},
                           {"camera_model", rig.camera(0).model->Name()},
                           {"path_length_m", drive.path_length_m()},
                           {"body_frame", "x forward, y left, z up; origin above the road"}};
  const NodeId session_id = graph.AddNode(session_node).id;
  graph.AddEdge(Edge(environment_id, session_id, EdgeType::kHierarchy));

  // Road layer.
  std::vector<NodeId> intersection_ids;
  for (size_t i = 0; i < roads.intersections().size(); ++i) intersection_ids.push_back(ids.Next());
  std::vector<NodeId> road_ids;
  for (size_t i = 0; i < roads.segments().size(); ++i) road_ids.push_back(ids.Next());
  for (size_t i = 0; i < roads.intersections().size(); ++i) {
    const Intersection& crossing = roads.intersections()[i];
    std::set<std::string> streets;
    Json segment_nodes = Json::array();
    for (const int segment : crossing.segments) {
      streets.insert(roads.segments().at(static_cast<size_t>(segment)).name);
      segment_nodes.push_back(road_ids.at(static_cast<size_t>(segment)));
    }
    IntersectionAttributes attributes;
    attributes.position = Eigen::Vector3d(crossing.position.x(), crossing.position.y(), 0.0);
    // The crossing is a square of the road width: this radius covers it.
    attributes.radius_m = roads.half_width() * std::sqrt(2.0);
    for (const std::string& street : streets) {
      attributes.name += (attributes.name.empty() ? "" : " & ") + street;
    }
    Node node(intersection_ids[i], attributes);
    node.metadata = {{"type", std::string(IntersectionTypeName(crossing.type))},
                     {"world_id", crossing.id},
                     {"column", crossing.column},
                     {"row", crossing.row},
                     {"segments", segment_nodes}};
    graph.AddNode(node);
    graph.AddEdge(Edge(environment_id, node.id, EdgeType::kHierarchy));
  }
  for (size_t i = 0; i < roads.segments().size(); ++i) {
    const RoadSegment& segment = roads.segments()[i];
    RoadSegmentAttributes attributes;
    for (const Eigen::Vector2d& point : segment.polyline) {
      attributes.centerline.emplace_back(point.x(), point.y(), 0.0);
    }
    attributes.width_m = segment.width_m;
    attributes.name = segment.name;
    Node node(road_ids[i], attributes);
    node.metadata = {{"world_id", segment.id},
                     {"from", intersection_ids.at(static_cast<size_t>(segment.from))},
                     {"to", intersection_ids.at(static_cast<size_t>(segment.to))},
                     {"direction", segment.east_west ? "east-west" : "north-south"},
                     {"lanes", 2},
                     {"length_m", segment.length()}};
    graph.AddNode(node);
    graph.AddEdge(Edge(environment_id, node.id, EdgeType::kHierarchy));
  }

  // What every frame sees (all cameras at keyframes, the first elsewhere).
  std::vector<std::vector<std::pair<size_t, std::vector<int>>>> seen(frames.size());
  ParallelFor(static_cast<int>(frames.size()), threads, [&](int k) {
    const bool keyframe = k % options.keyframe_every == 0;
    for (size_t o = 0; o < objects.size(); ++o) {
      std::vector<int> cams = VisibleCameras(world, rig, frames[k].world_from_body, objects[o],
                                             options.visibility, !keyframe);
      if (!cams.empty()) seen[k].emplace_back(o, std::move(cams));
    }
  });
  std::vector<int64_t> observation_count(objects.size(), 0);
  std::vector<TimestampNs> first_seen(objects.size(), 0);
  std::vector<TimestampNs> last_seen(objects.size(), 0);
  for (size_t k = 0; k < frames.size(); ++k) {
    for (const auto& [o, cams] : seen[k]) {
      if (observation_count[o]++ == 0) first_seen[o] = frames[k].timestamp_ns;
      last_seen[o] = frames[k].timestamp_ns;
    }
  }

  // Object layer.
  std::vector<NodeId> object_ids;
  object_ids.reserve(objects.size());
  size_t objects_seen = 0;
  for (size_t o = 0; o < objects.size(); ++o) {
    const WorldObject& object = objects[o];
    ObjectAttributes attributes;
    attributes.center = object.center;
    attributes.semi_axes = object.semi_axes;
    attributes.rotation = object.rotation;
    attributes.label = object.class_name;
    attributes.label_score = 1.0;
    attributes.observation_count = observation_count[o];
    attributes.first_seen_ns = first_seen[o];
    attributes.last_seen_ns = last_seen[o];
    attributes.session = session_id;
    if (observation_count[o] > 0) ++objects_seen;
    Node node(ids.Next(), attributes);
    if (options.embedding_dimension > 0) {
      node.embedding =
          SyntheticInstanceEmbedding(object.class_name, object.id, options.seed,
                                     options.embedding_dimension, options.embedding_spread);
    }
    node.metadata = {{"instance_id", object.id},
                     {"on_road", object.on_road},
                     {"road_segment", object.road_segment}};
    const NodeId id = graph.AddNode(std::move(node)).id;
    object_ids.push_back(id);
    const bool has_road =
        object.road_segment >= 0 && static_cast<size_t>(object.road_segment) < road_ids.size();
    if (has_road) {
      const NodeId road = road_ids[static_cast<size_t>(object.road_segment)];
      graph.AddEdge(Edge(road, id, EdgeType::kHierarchy));
      Edge on_road(id, road, EdgeType::kObjectOnRoad);
      on_road.metadata = {{"on_road", object.on_road}};
      graph.AddEdge(on_road);
    } else {
      graph.AddEdge(Edge(environment_id, id, EdgeType::kHierarchy));
    }
  }
  // Neighbours through a grid of cells one radius wide.
  if (options.near_object_radius_m > 0.0) {
    const double cell = options.near_object_radius_m;
    std::map<std::pair<int64_t, int64_t>, std::vector<size_t>> cells;
    const auto cell_of = [cell](const Eigen::Vector3d& p) {
      return std::make_pair(static_cast<int64_t>(std::floor(p.x() / cell)),
                            static_cast<int64_t>(std::floor(p.y() / cell)));
    };
    for (size_t o = 0; o < objects.size(); ++o) cells[cell_of(objects[o].center)].push_back(o);
    for (size_t a = 0; a < objects.size(); ++a) {
      const auto [cx, cy] = cell_of(objects[a].center);
      for (int64_t dx = -1; dx <= 1; ++dx) {
        for (int64_t dy = -1; dy <= 1; ++dy) {
          const auto it = cells.find({cx + dx, cy + dy});
          if (it == cells.end()) continue;
          for (const size_t b : it->second) {
            if (b <= a) continue;
            const double distance = (objects[a].center - objects[b].center).norm();
            if (distance < options.near_object_radius_m) {
              graph.AddEdge(
                  Edge(object_ids[a], object_ids[b], EdgeType::kObjectNearObject, distance));
            }
          }
        }
      }
    }
  }

  // Point layer: keyframes, their observations and points.
  std::vector<size_t> keyframe_frames;
  for (size_t k = 0; k < frames.size(); k += static_cast<size_t>(options.keyframe_every)) {
    keyframe_frames.push_back(k);
  }
  std::vector<PixelGrid> grids(rig.size());
  const int cameras_count = static_cast<int>(rig.size());
  for (int c = 0; c < cameras_count; ++c) {
    PixelGrid& grid = grids[c];
    grid.budget = options.points_per_keyframe / cameras_count +
                  (c < options.points_per_keyframe % cameras_count ? 1 : 0);
    const double rays = static_cast<double>(grid.budget) * kRayOversampling;
    const double aspect =
        static_cast<double>(rig.camera(c).model->width()) / rig.camera(c).model->height();
    grid.columns = std::max(1, static_cast<int>(std::lround(std::sqrt(rays * aspect))));
    grid.rows = std::max(1, static_cast<int>(std::ceil(rays / grid.columns)));
  }
  std::vector<PointChunkAttributes> chunks(keyframe_frames.size());
  if (options.points_per_keyframe > 0) {
    ParallelFor(static_cast<int>(keyframe_frames.size()), threads, [&](int i) {
      const size_t k = keyframe_frames[i];
      chunks[i] = CastKeyframePoints(world, rig, frames[k].world_from_body, grids,
                                     options.max_point_range_m,
                                     Mix64(Mix64(options.seed, 0x706f696e74ULL), k));  // "point"
    });
  }

  std::vector<NodeId> keyframe_ids;
  std::map<size_t, std::vector<size_t>> keyframes_of_object;  // object -> keyframe positions
  size_t observations = 0;
  size_t points = 0;
  for (size_t i = 0; i < keyframe_frames.size(); ++i) {
    const size_t k = keyframe_frames[i];
    const DriveFrame& frame = frames[k];
    KeyframeAttributes attributes;
    attributes.map_from_body = frame.world_from_body;
    attributes.timestamp_ns = frame.timestamp_ns;
    attributes.session = session_id;
    attributes.frame_index = static_cast<int64_t>(k);
    Node node(ids.Next(), attributes);
    node.metadata = {{"distance_m", frame.distance_m}, {"speed_mps", frame.speed_mps}};
    if (frame.road_segment >= 0 && static_cast<size_t>(frame.road_segment) < road_ids.size()) {
      node.metadata["road_segment"] = road_ids[static_cast<size_t>(frame.road_segment)];
    }
    const NodeId id = graph.AddNode(std::move(node)).id;
    graph.AddEdge(Edge(session_id, id, EdgeType::kHierarchy));
    if (!keyframe_ids.empty()) {
      Edge odometry(keyframe_ids.back(), id, EdgeType::kOdometry);
      const Rigid3d& previous = frames[keyframe_frames[i - 1]].world_from_body;
      odometry.target_from_source = frame.world_from_body.Inverse() * previous;
      odometry.metadata = {{"frames", k - keyframe_frames[i - 1]}};
      graph.AddEdge(odometry);
    }
    for (const auto& [o, cams] : seen[k]) {
      Edge observation(id, object_ids[o], EdgeType::kObservation, static_cast<double>(cams.size()));
      Json names = Json::array();
      for (const int c : cams) names.push_back(rig.camera(static_cast<size_t>(c)).name);
      observation.metadata = {{"cameras", names}};
      graph.AddEdge(observation);
      keyframes_of_object[o].push_back(i);
      ++observations;
    }
    keyframe_ids.push_back(id);
    if (options.points_per_keyframe > 0) {
      PointChunkAttributes& chunk = chunks[i];
      chunk.keyframe = id;
      points += chunk.points.size();
      const NodeId chunk_id = graph.AddNode(Node(ids.Next(), std::move(chunk))).id;
      graph.AddEdge(Edge(id, chunk_id, EdgeType::kHierarchy));
    }
  }
  // Covisibility: keyframes that see common objects (weight = how many).
  std::map<std::pair<size_t, size_t>, int> shared;
  for (const auto& [o, positions] : keyframes_of_object) {
    for (size_t a = 0; a < positions.size(); ++a) {
      for (size_t b = a + 1; b < positions.size(); ++b) ++shared[{positions[a], positions[b]}];
    }
  }
  for (const auto& [pair, count] : shared) {
    if (count < options.min_shared_objects) continue;
    Edge covisibility(keyframe_ids[pair.first], keyframe_ids[pair.second], EdgeType::kCovisibility,
                      count);
    covisibility.metadata = {{"shared_objects", count}};
    graph.AddEdge(covisibility);
  }

  // Loops: returns to a place driven through much earlier, each keyframe
  // joined to the nearest such earlier keyframe (target = the earlier one).
  size_t loops = 0;
  for (size_t j = 0; options.loop_radius_m > 0.0 && j < keyframe_frames.size(); ++j) {
    const DriveFrame& later = frames[keyframe_frames[j]];
    double best = options.loop_radius_m;
    size_t match = keyframe_frames.size();
    for (size_t i = 0; i < j; ++i) {
      const DriveFrame& earlier = frames[keyframe_frames[i]];
      if (later.distance_m - earlier.distance_m < options.loop_min_separation_m) break;
      const double distance =
          (later.world_from_body.translation - earlier.world_from_body.translation).norm();
      if (distance <= best) {
        best = distance;
        match = i;
      }
    }
    if (match == keyframe_frames.size()) continue;
    const Rigid3d& map_from_earlier = frames[keyframe_frames[match]].world_from_body;
    Edge loop(keyframe_ids[j], keyframe_ids[match], EdgeType::kLoop);
    loop.target_from_source = map_from_earlier.Inverse() * later.world_from_body;
    const double heading_deg =
        RotationAngle(map_from_earlier.rotation.inverse() * later.world_from_body.rotation) *
        180.0 / 3.14159265358979323846;
    loop.metadata = {{"distance_m", best}, {"rotation_deg", heading_deg}, {"ground_truth", true}};
    graph.AddEdge(loop);
    ++loops;
  }

  if (stats != nullptr) {
    stats->loops = loops;
    stats->keyframes = keyframe_ids.size();
    stats->objects = objects.size();
    stats->objects_seen = objects_seen;
    stats->observations = observations;
    stats->points = points;
  }
  return graph;
}

GtMapSummary WriteGroundTruthMap(const SceneGraph& graph, const std::filesystem::path& map_dir,
                                 const std::string& session, bool sync) {
  if (map_dir.empty()) ThrowInputError("gt-map", "no map folder given");
  MapStoreOptions store_options = MapStore::WriteOptions();
  store_options.sync = sync;
  std::unique_ptr<MapStore> store = MapStore::OpenOrCreate(map_dir.string(), store_options);
  GtMapSummary summary;
  summary.map_dir = map_dir;
  summary.version =
      store->Commit(graph, CommitInfo("synth", session, 0, "ground truth of a synthetic drive"));
  summary.nodes = graph.num_nodes();
  summary.edges = graph.num_edges();
  // Measured after closing: an open store also holds its write-ahead log.
  store.reset();
  std::error_code error;
  for (std::filesystem::recursive_directory_iterator it(map_dir, error), end; !error && it != end;
       it.increment(error)) {
    if (it->is_regular_file(error)) summary.bytes_on_disk += it->file_size(error);
  }
  return summary;
}

}  // namespace mcoo::synthetic
