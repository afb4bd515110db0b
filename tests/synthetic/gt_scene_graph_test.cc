// The ground-truth scene graph of a synthetic drive, checked against the
// files `mcoo synth` writes (objects_gt.json, roads.json, groundtruth.tum)
// and against independent projections and ray casts through the rig.

#include "slam/synthetic/gt_scene_graph.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <iterator>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "graph/scene/node_json.h"
#include "graph/trajectory/trajectory_io.h"
#include "graph/util/error.h"
#include "slam/objects/object_embedding.h"
#include "slam/rig/rig_presets.h"
#include "slam/synthetic/synthetic_sequence.h"
#include "test_util.h"

namespace mcoo::synthetic {
namespace {

using ::mcoo::objects::EmbeddingCosine;

using Json = nlohmann::json;

constexpr int kFrames = 40;
constexpr int kKeyframeEvery = 5;
constexpr int kPointsPerKeyframe = 240;
constexpr int kDimension = 128;

double Norm(const std::vector<float>& v) {
  double squared = 0.0;
  for (const float x : v) squared += static_cast<double>(x) * x;
  return std::sqrt(squared);
}

// The whole graph as JSON, embeddings and points included.
Json GraphJson(const SceneGraph& graph) {
  Json nodes = Json::array();
  NodeJsonOptions options;
  options.embedding = true;
  options.points = true;
  for (const auto& [id, node] : graph.nodes()) nodes.push_back(NodeToJson(node, options));
  Json edges = Json::array();
  for (const auto& [key, edge] : graph.edges()) edges.push_back(EdgeToJson(edge));
  return {{"nodes", nodes}, {"edges", edges}};
}

// Where two JSON dumps first differ, with some context ("" when equal).
std::string FirstDifference(const std::string& a, const std::string& b) {
  if (a == b) return "";
  size_t i = 0;
  while (i < a.size() && i < b.size() && a[i] == b[i]) ++i;
  const size_t from = i > 80 ? i - 80 : 0;
  return "at " + std::to_string(i) + ": ..." + a.substr(from, 160) + " vs ..." +
         b.substr(from, 160);
}

// A drive written by WriteSyntheticSequence (ground truth only) and the
// graph built from the same world, drive and rig.
struct Scene {
  testing::TempDir dir;
  SynthOptions synth;
  Rig rig;
  std::unique_ptr<SyntheticWorld> world;
  std::unique_ptr<Drive> drive;
  GtSceneGraphOptions options;
  GtSceneGraphStats stats;
  SceneGraph graph;
  Json objects_gt;
  Json roads_json;
  Trajectory ground_truth;

  explicit Scene(const std::string& preset, int threads = 0) {
    synth.out_dir = dir / "seq";
    synth.seed = 7;
    synth.rig.preset = preset;
    synth.drive.frames = kFrames;
    synth.write_images = false;
    WriteSyntheticSequence(synth);
    objects_gt = Json::parse(testing::ReadFile(dir / "seq" / "objects_gt.json"));
    roads_json = Json::parse(testing::ReadFile(dir / "seq" / "roads.json"));
    ground_truth = ReadTrajectory((dir / "seq" / "groundtruth.tum").string());

    const SynthOptions resolved = ResolveSynthSeeds(synth);
    rig = MakeRigPreset(resolved.rig);
    world = std::make_unique<SyntheticWorld>(resolved.world);
    drive = std::make_unique<Drive>(world->roads(), resolved.drive);
    options.seed = synth.seed;
    options.keyframe_every = kKeyframeEvery;
    options.points_per_keyframe = kPointsPerKeyframe;
    options.embedding_dimension = kDimension;
    options.rig_name = preset;
    options.sequence = "synthetic/seq";  // not the temp folder: graphs of two scenes compare equal
    options.threads = threads;
    graph = BuildGroundTruthSceneGraph(*world, *drive, rig, options, &stats);
  }

  std::vector<const Node*> OfType(NodeType type) const {
    std::vector<const Node*> nodes;
    for (const NodeId id : graph.NodesOfType(type)) nodes.push_back(&graph.GetNode(id));
    return nodes;
  }
};

class GtSceneGraphTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { scene_ = new Scene("surround4"); }
  static void TearDownTestSuite() {
    delete scene_;
    scene_ = nullptr;
  }
  static Scene* scene_;
};
Scene* GtSceneGraphTest::scene_ = nullptr;

TEST_F(GtSceneGraphTest, RootSessionAndCounts) {
  const Scene& s = *scene_;
  const auto environments = s.OfType(NodeType::kEnvironment);
  const auto sessions = s.OfType(NodeType::kSession);
  ASSERT_EQ(environments.size(), 1u);
  ASSERT_EQ(sessions.size(), 1u);
  const auto& session = sessions[0]->As<SessionAttributes>();
  EXPECT_EQ(session.name, "synth-seed7");
  EXPECT_EQ(session.rig, "surround4");
  EXPECT_EQ(session.sequence, "synthetic/seq");
  EXPECT_EQ(session.start_ns, s.ground_truth.poses.front().timestamp_ns);
  EXPECT_EQ(session.end_ns, s.ground_truth.poses.back().timestamp_ns);
  EXPECT_EQ(s.graph.Parent(sessions[0]->id), environments[0]->id);
  ASSERT_TRUE(s.graph.embedding_model());
  EXPECT_EQ(s.graph.embedding_model()->name, "mcoo-synthetic-class-v1");
  EXPECT_EQ(s.graph.embedding_model()->dimension, kDimension);
  EXPECT_EQ(s.stats.keyframes,
            static_cast<size_t>((kFrames + kKeyframeEvery - 1) / kKeyframeEvery));
  EXPECT_EQ(s.stats.observations, s.graph.CountOfEdgeType(EdgeType::kObservation));
  EXPECT_GT(s.stats.observations, 50u);
  EXPECT_GT(s.stats.objects_seen, 20u);
  EXPECT_LT(s.stats.objects_seen, s.stats.objects);  // 40 frames do not see the whole town
  EXPECT_EQ(s.stats.loops, 0u);                      // nor come back anywhere
}

TEST_F(GtSceneGraphTest, RoadsMatchRoadsJson) {
  const Scene& s = *scene_;
  const auto roads = s.OfType(NodeType::kRoadSegment);
  const auto crossings = s.OfType(NodeType::kIntersection);
  ASSERT_EQ(roads.size(), s.roads_json["segments"].size());
  ASSERT_EQ(crossings.size(), s.roads_json["intersections"].size());
  const NodeId root = s.OfType(NodeType::kEnvironment)[0]->id;
  std::map<int, const Node*> road_by_world_id;
  for (const Node* road : roads) {
    EXPECT_EQ(s.graph.Parent(road->id), root);
    road_by_world_id[road->metadata.at("world_id").get<int>()] = road;
  }
  for (const Json& segment : s.roads_json["segments"]) {
    const Node* node = road_by_world_id.at(segment["id"].get<int>());
    const auto& road = node->As<RoadSegmentAttributes>();
    EXPECT_EQ(road.name, segment["name"].get<std::string>());
    EXPECT_DOUBLE_EQ(road.width_m, segment["width_m"].get<double>());
    ASSERT_EQ(road.centerline.size(), segment["polyline"].size());
    for (size_t i = 0; i < road.centerline.size(); ++i) {
      EXPECT_DOUBLE_EQ(road.centerline[i].x(), segment["polyline"][i][0].get<double>());
      EXPECT_DOUBLE_EQ(road.centerline[i].y(), segment["polyline"][i][1].get<double>());
      EXPECT_EQ(road.centerline[i].z(), 0.0);
    }
    // Its ends are the intersections roads.json names.
    const Node& from = s.graph.GetNode(node->metadata.at("from").get<NodeId>());
    EXPECT_EQ(from.metadata.at("world_id"), segment["from"]);
  }
  std::map<int, const Node*> crossing_by_world_id;
  for (const Node* node : crossings) crossing_by_world_id[node->metadata.at("world_id")] = node;
  for (const Json& crossing : s.roads_json["intersections"]) {
    const Node* node = crossing_by_world_id.at(crossing["id"].get<int>());
    EXPECT_EQ(s.graph.Parent(node->id), root);
    EXPECT_EQ(node->metadata.at("type"), crossing["type"]);
    const auto& attributes = node->As<IntersectionAttributes>();
    EXPECT_DOUBLE_EQ(attributes.position.x(), crossing["position"][0].get<double>());
    EXPECT_DOUBLE_EQ(attributes.position.y(), crossing["position"][1].get<double>());
    EXPECT_GE(attributes.radius_m, 6.0);
    EXPECT_FALSE(attributes.name.empty());
  }
}

TEST_F(GtSceneGraphTest, ObjectsMatchObjectsGt) {
  const Scene& s = *scene_;
  const auto objects = s.OfType(NodeType::kObject);
  const Json& expected = s.objects_gt["objects"];
  ASSERT_EQ(objects.size(), expected.size());
  std::map<int64_t, const Node*> by_instance;
  for (const Node* node : objects) by_instance[node->metadata.at("instance_id")] = node;
  ASSERT_EQ(by_instance.size(), expected.size());
  std::map<int, NodeId> road_node;
  for (const Node* road : s.OfType(NodeType::kRoadSegment)) {
    road_node[road->metadata.at("world_id").get<int>()] = road->id;
  }
  const NodeId session = s.OfType(NodeType::kSession)[0]->id;
  std::set<std::string> classes;
  for (const Json& truth : expected) {
    const Node& node = *by_instance.at(truth["id"].get<int64_t>());
    const auto& object = node.As<ObjectAttributes>();
    EXPECT_EQ(object.label, truth["class"].get<std::string>());
    classes.insert(object.label);
    EXPECT_EQ(object.label_score, 1.0);
    EXPECT_EQ(object.session, session);
    for (int i = 0; i < 3; ++i) {
      EXPECT_DOUBLE_EQ(object.center[i], truth["center"][i].get<double>());
      EXPECT_DOUBLE_EQ(object.semi_axes[i], truth["semi_axes"][i].get<double>());
    }
    const Eigen::Quaterniond q(
        truth["rotation"][3].get<double>(), truth["rotation"][0].get<double>(),
        truth["rotation"][1].get<double>(), truth["rotation"][2].get<double>());
    EXPECT_LT(q.angularDistance(object.rotation), 1e-9);
    // Parent and object_on_road edge: the road segment objects_gt.json names.
    const NodeId road = road_node.at(truth["road_segment"].get<int>());
    EXPECT_EQ(s.graph.Parent(node.id), road);
    const auto on_road = s.graph.EdgesOf(node.id, EdgeType::kObjectOnRoad);
    ASSERT_EQ(on_road.size(), 1u);
    EXPECT_EQ(on_road[0]->source, node.id);
    EXPECT_EQ(on_road[0]->target, road);
    EXPECT_EQ(on_road[0]->metadata.at("on_road"), truth["on_road"]);
    EXPECT_EQ(node.embedding.size(), static_cast<size_t>(kDimension));
    // Seen objects have consistent counts and times.
    const size_t keyframe_observations = s.graph.EdgesOf(node.id, EdgeType::kObservation).size();
    EXPECT_GE(object.observation_count, static_cast<int64_t>(keyframe_observations));
    EXPECT_LE(object.observation_count, kFrames);
    if (object.observation_count > 0) {
      EXPECT_LE(object.first_seen_ns, object.last_seen_ns);
    } else {
      EXPECT_EQ(keyframe_observations, 0u);
    }
  }
  EXPECT_EQ(classes.size(), s.objects_gt["classes"].size());
  EXPECT_EQ(s.graph.CountOfEdgeType(EdgeType::kObjectOnRoad), expected.size());
}

TEST_F(GtSceneGraphTest, NearObjectEdgesJoinEveryClosePair) {
  const Scene& s = *scene_;
  const auto objects = s.OfType(NodeType::kObject);
  size_t close_pairs = 0;
  for (size_t a = 0; a < objects.size(); ++a) {
    for (size_t b = a + 1; b < objects.size(); ++b) {
      const double distance =
          (objects[a]->As<ObjectAttributes>().center - objects[b]->As<ObjectAttributes>().center)
              .norm();
      const Edge* edge =
          s.graph.FindEdge({objects[a]->id, objects[b]->id, EdgeType::kObjectNearObject});
      if (distance < 10.0) {
        ++close_pairs;
        ASSERT_NE(edge, nullptr) << distance;
        EXPECT_NEAR(edge->weight, distance, 1e-12);
      } else {
        EXPECT_EQ(edge, nullptr) << distance;
      }
    }
  }
  EXPECT_EQ(close_pairs, s.graph.CountOfEdgeType(EdgeType::kObjectNearObject));
  EXPECT_GT(close_pairs, objects.size() / 2);
}

TEST_F(GtSceneGraphTest, KeyframesMatchGroundTruthTum) {
  const Scene& s = *scene_;
  const auto keyframes = s.OfType(NodeType::kKeyframe);
  ASSERT_EQ(keyframes.size(), s.stats.keyframes);
  const NodeId session = s.OfType(NodeType::kSession)[0]->id;
  std::map<int64_t, const Node*> by_frame;
  for (const Node* node : keyframes) {
    const auto& keyframe = node->As<KeyframeAttributes>();
    EXPECT_EQ(keyframe.frame_index % kKeyframeEvery, 0);
    EXPECT_EQ(keyframe.session, session);
    EXPECT_EQ(s.graph.Parent(node->id), session);
    const StampedPose& truth = s.ground_truth.poses.at(static_cast<size_t>(keyframe.frame_index));
    EXPECT_EQ(keyframe.timestamp_ns, truth.timestamp_ns);
    EXPECT_LT((keyframe.map_from_body.translation - truth.world_from_body.translation).norm(),
              1e-9);
    EXPECT_LT(keyframe.map_from_body.rotation.angularDistance(truth.world_from_body.rotation),
              1e-9);
    by_frame[keyframe.frame_index] = node;
  }
  ASSERT_EQ(by_frame.size(), keyframes.size());
  EXPECT_EQ(by_frame.begin()->first, 0);
  // Odometry joins consecutive keyframes with the relative pose.
  EXPECT_EQ(s.graph.CountOfEdgeType(EdgeType::kOdometry), keyframes.size() - 1);
  for (auto it = by_frame.begin(); std::next(it) != by_frame.end(); ++it) {
    const Node& a = *it->second;
    const Node& b = *std::next(it)->second;
    const Edge* odometry = s.graph.FindEdge({a.id, b.id, EdgeType::kOdometry});
    ASSERT_NE(odometry, nullptr);
    ASSERT_TRUE(odometry->target_from_source);
    const Rigid3d& map_from_a = a.As<KeyframeAttributes>().map_from_body;
    const Rigid3d& map_from_b = b.As<KeyframeAttributes>().map_from_body;
    const Rigid3d recovered = map_from_b * *odometry->target_from_source;
    EXPECT_LT((recovered.translation - map_from_a.translation).norm(), 1e-9);
    EXPECT_LT(recovered.rotation.angularDistance(map_from_a.rotation), 1e-9);
  }
}

TEST_F(GtSceneGraphTest, CovisibilityCountsSharedObjects) {
  const Scene& s = *scene_;
  ASSERT_GT(s.graph.CountOfEdgeType(EdgeType::kCovisibility), 0u);
  const auto observed = [&](NodeId keyframe) {
    std::set<NodeId> objects;
    for (const Edge* edge : s.graph.EdgesOf(keyframe, EdgeType::kObservation)) {
      objects.insert(edge->target);
    }
    return objects;
  };
  const auto keyframes = s.OfType(NodeType::kKeyframe);
  for (size_t a = 0; a < keyframes.size(); ++a) {
    for (size_t b = a + 1; b < keyframes.size(); ++b) {
      const std::set<NodeId> oa = observed(keyframes[a]->id);
      const std::set<NodeId> ob = observed(keyframes[b]->id);
      std::vector<NodeId> common;
      std::set_intersection(oa.begin(), oa.end(), ob.begin(), ob.end(), std::back_inserter(common));
      const Edge* edge =
          s.graph.FindEdge({keyframes[a]->id, keyframes[b]->id, EdgeType::kCovisibility});
      if (common.empty()) {
        EXPECT_EQ(edge, nullptr);
      } else {
        ASSERT_NE(edge, nullptr);
        EXPECT_EQ(edge->weight, static_cast<double>(common.size()));
      }
    }
  }
}

// An independent visibility oracle: the longest projected ellipsoid axis and
// a ray from the camera centre to the object's centre.
struct CameraView {
  bool in_image = false;      // the centre projects into the image
  double size_px = 0.0;       // longest projected axis
  bool clear_centre = false;  // the ray to the centre first hits this object
};

CameraView ViewOf(const SyntheticWorld& world, const RigCamera& camera,
                  const Rigid3d& world_from_body, const WorldObject& object) {
  CameraView view;
  const Rigid3d world_from_cam = world_from_body * camera.body_from_cam;
  const Rigid3d cam_from_world = world_from_cam.Inverse();
  const Eigen::Matrix3d axes = object.rotation.toRotationMatrix();
  for (int i = 0; i < 3; ++i) {
    const auto a =
        camera.model->Project(cam_from_world * (object.center + axes.col(i) * object.semi_axes[i]));
    const auto b =
        camera.model->Project(cam_from_world * (object.center - axes.col(i) * object.semi_axes[i]));
    if (a && b) view.size_px = std::max(view.size_px, (*a - *b).norm());
  }
  view.in_image = camera.model->IsVisible(cam_from_world * object.center, 2.0);
  const Eigen::Vector3f origin = world_from_cam.translation.cast<float>();
  const Eigen::Vector3f towards = object.center.cast<float>() - origin;
  Hit hit;
  if (world.Intersect({origin, towards.normalized()}, towards.norm() + 0.05f, &hit) &&
      hit.primitive >= 0) {
    view.clear_centre = world.primitives()[hit.primitive].object_id == object.id;
  }
  return view;
}

void CheckObservations(const Scene& s, int* confirmed_absent_checks, int* confirmed_present) {
  const ObjectVisibilityOptions& visibility = s.options.visibility;
  std::map<NodeId, const WorldObject*> world_object;
  for (const Node* node : s.OfType(NodeType::kObject)) {
    world_object[node->id] = s.world->FindObject(node->metadata.at("instance_id").get<int64_t>());
  }
  for (const Node* node : s.OfType(NodeType::kKeyframe)) {
    const Rigid3d& pose = node->As<KeyframeAttributes>().map_from_body;
    std::set<NodeId> observed;
    for (const Edge* edge : s.graph.EdgesOf(node->id, EdgeType::kObservation)) {
      observed.insert(edge->target);
      const WorldObject& object = *world_object.at(edge->target);
      // Within range, and in front of (inside the image of) some camera.
      EXPECT_LE((object.center - pose.translation).norm(), visibility.max_range_m);
      const Json& cameras = edge->metadata.at("cameras");
      EXPECT_EQ(edge->weight, static_cast<double>(cameras.size()));
      ASSERT_GE(cameras.size(), 1u);
      for (const Json& name : cameras) {
        const RigCamera& camera = s.rig.camera(*s.rig.FindCamera(name.get<std::string>()));
        const Rigid3d cam_from_world = (pose * camera.body_from_cam).Inverse();
        const Eigen::Vector3d in_cam = cam_from_world * object.center;
        // Some part of the object is in the image: its bounding sphere
        // reaches inside the camera's field of view.
        const double radius = object.semi_axes.maxCoeff();
        const double angle = CameraModel::IncidenceAngle(in_cam);
        EXPECT_LE(angle, camera.model->MaxIncidenceAngle() +
                             std::asin(std::min(1.0, radius / in_cam.norm())))
            << object.class_name;
        EXPECT_GE(ViewOf(*s.world, camera, pose, object).size_px, visibility.min_size_px);
      }
    }
    for (const auto& [id, object] : world_object) {
      if (observed.count(id) != 0) continue;
      // Not observed: then no camera has a clear, large, central view of it.
      for (const RigCamera& camera : s.rig.cameras()) {
        const CameraView view = ViewOf(*s.world, camera, pose, *object);
        const bool obvious =
            view.in_image && view.clear_centre && view.size_px >= 2.0 * visibility.min_size_px &&
            (object->center - pose.translation).norm() < visibility.max_range_m - 1.0;
        EXPECT_FALSE(obvious) << object->class_name << " " << object->id << " frame "
                              << node->As<KeyframeAttributes>().frame_index << " camera "
                              << camera.name;
        ++*confirmed_absent_checks;
      }
    }
    for (const NodeId id : observed) {
      const WorldObject& object = *world_object.at(id);
      for (const RigCamera& camera : s.rig.cameras()) {
        const CameraView view = ViewOf(*s.world, camera, pose, object);
        if (view.in_image && view.clear_centre) {
          ++*confirmed_present;
          break;
        }
      }
    }
  }
}

TEST_F(GtSceneGraphTest, ObservationsAgreeWithAnIndependentProjection) {
  int absent = 0;
  int present = 0;
  CheckObservations(*scene_, &absent, &present);
  EXPECT_GT(absent, 1000);
  EXPECT_GT(present, 50);  // many observations are confirmed by a clear central ray
}

TEST(GtSceneGraphMonoTest, AForwardCameraNeverSeesWhatIsBehind) {
  const Scene s("mono");
  ASSERT_GT(s.graph.CountOfEdgeType(EdgeType::kObservation), 5u);
  std::map<NodeId, const WorldObject*> world_object;
  for (const Node* node : s.OfType(NodeType::kObject)) {
    world_object[node->id] = s.world->FindObject(node->metadata.at("instance_id").get<int64_t>());
  }
  for (const auto& [key, edge] : s.graph.edges()) {
    if (edge.type != EdgeType::kObservation) continue;
    const Rigid3d& pose = s.graph.GetNode(edge.source).As<KeyframeAttributes>().map_from_body;
    const Eigen::Vector3d in_body = pose.Inverse() * world_object.at(edge.target)->center;
    EXPECT_GT(in_body.x(), 0.0);  // ahead of the car
  }
  int absent = 0;
  int present = 0;
  CheckObservations(s, &absent, &present);
  EXPECT_GT(present, 5);
}

// The label a surface should carry, decided independently of SurfaceLabel:
// nullptr-free sets of acceptable labels.
std::set<std::string> ExpectedLabels(const SyntheticWorld& world, const Hit& hit,
                                     const Eigen::Vector3f& point) {
  if (hit.primitive < 0) {
    double distance = 0.0;
    world.roads().NearestSegment(point.head<2>().cast<double>(), &distance);
    if (distance < world.roads().half_width() - 0.05) return {"road"};
    return {"road", "grass"};
  }
  const Primitive& primitive = world.primitives()[hit.primitive];
  if (primitive.object_id > 0) return {world.FindObject(primitive.object_id)->class_name};
  if (primitive.material == Material::kFacade) return {"building"};
  if (primitive.material == Material::kPlatform) {
    // Blocks are axis-aligned boxes: distance to the block's edge.
    const float edge = std::min(primitive.size.x() - std::abs(point.x() - primitive.center.x()),
                                primitive.size.y() - std::abs(point.y() - primitive.center.y()));
    if (edge < world.options().roads.sidewalk_width_m - 0.05f) return {"sidewalk"};
    if (edge > world.options().roads.sidewalk_width_m + 0.05f) return {"grass"};
    return {"sidewalk", "grass"};
  }
  return {};
}

TEST_F(GtSceneGraphTest, PointsLieOnTheSurfacesTheirLabelsName) {
  const Scene& s = *scene_;
  const auto chunks = s.OfType(NodeType::kPointChunk);
  ASSERT_EQ(chunks.size(), s.stats.keyframes);
  std::set<std::string> labels;
  std::set<std::array<uint8_t, 3>> colours;
  size_t points = 0;
  size_t checked = 0;
  size_t on_surface = 0;
  for (const Node* node : chunks) {
    const auto& chunk = node->As<PointChunkAttributes>();
    ASSERT_EQ(s.graph.Parent(node->id), chunk.keyframe);
    EXPECT_LE(chunk.points.size(), static_cast<size_t>(kPointsPerKeyframe));
    EXPECT_GE(chunk.points.size(), static_cast<size_t>(kPointsPerKeyframe) * 9 / 10);
    points += chunk.points.size();
    const Rigid3d& pose = s.graph.GetNode(chunk.keyframe).As<KeyframeAttributes>().map_from_body;
    for (const MapPoint& point : chunk.points) {
      EXPECT_EQ(point.segment, kInvalidNodeId);
      labels.insert(chunk.LabelOf(point));
      colours.insert(point.rgb);
      // Re-intersect from each camera centre: one of them reaches the point
      // at its depth, on a surface whose label matches.
      ++checked;
      bool found = false;
      for (const RigCamera& camera : s.rig.cameras()) {
        const Eigen::Vector3f origin = (pose * camera.body_from_cam).translation.cast<float>();
        const Eigen::Vector3f towards = point.position - origin;
        const float depth = towards.norm();
        if (depth > s.options.max_point_range_m + 0.01) continue;
        Hit hit;
        if (!s.world->Intersect({origin, towards / depth}, depth + 0.5f, &hit)) continue;
        if (std::abs(hit.t - depth) > 2e-3f + 1e-4f * depth) continue;
        const std::set<std::string> expected = ExpectedLabels(*s.world, hit, point.position);
        if (expected.count(chunk.LabelOf(point)) == 0) continue;
        found = true;
        break;
      }
      if (found) ++on_surface;
    }
  }
  EXPECT_EQ(points, s.stats.points);
  // Grazing rays may re-hit a neighbouring surface; nearly all must agree.
  EXPECT_GE(static_cast<double>(on_surface), 0.995 * static_cast<double>(checked))
      << on_surface << " of " << checked;
  for (const char* label : {"road", "sidewalk", "building"})
    EXPECT_EQ(labels.count(label), 1u) << label;
  EXPECT_GE(labels.size(), 7u);  // and several object classes
  EXPECT_GT(colours.size(), 100u);
}

TEST(GtSceneGraphEmbeddingTest, PrototypesAreUnitStableAndGrouped) {
  const std::vector<float> car = SyntheticClassEmbedding("car", 512);
  EXPECT_NEAR(Norm(car), 1.0, 1e-6);
  EXPECT_EQ(car, SyntheticClassEmbedding("car", 512));
  // Similar classes share a direction; others are nearly orthogonal.
  EXPECT_NEAR(EmbeddingCosine(car, SyntheticClassEmbedding("truck", 512)), 0.5, 0.12);
  EXPECT_NEAR(EmbeddingCosine(car, SyntheticClassEmbedding("bicycle", 512)), 0.0, 0.15);
  EXPECT_NEAR(EmbeddingCosine(car, SyntheticClassEmbedding("tree", 512)), 0.0, 0.15);
  EXPECT_NEAR(EmbeddingCosine(SyntheticClassEmbedding("bench", 512),
                              SyntheticClassEmbedding("mailbox", 512)),
              0.5, 0.12);
  EXPECT_NEAR(Norm(SyntheticClassEmbedding("zebra crossing", 64)), 1.0, 1e-6);
  EXPECT_THROW(SyntheticClassEmbedding("car", 0), InputError);
  // The instance noise gives cosine ~ 1 / sqrt(1 + spread^2) to the prototype.
  const std::vector<float> instance = SyntheticInstanceEmbedding("car", 12, 3, 512, 0.35);
  EXPECT_NEAR(Norm(instance), 1.0, 1e-6);
  EXPECT_NEAR(EmbeddingCosine(instance, car), 1.0 / std::sqrt(1.0 + 0.35 * 0.35), 0.03);
  EXPECT_NE(instance, SyntheticInstanceEmbedding("car", 13, 3, 512, 0.35));
  EXPECT_NE(instance, SyntheticInstanceEmbedding("car", 12, 4, 512, 0.35));
  EXPECT_EQ(instance, SyntheticInstanceEmbedding("car", 12, 3, 512, 0.35));
}

TEST_F(GtSceneGraphTest, ObjectEmbeddingsSeparateClasses) {
  const Scene& s = *scene_;
  const auto objects = s.OfType(NodeType::kObject);
  double min_same = 1.0;
  double max_cross_group = -1.0;
  double same_sum = 0.0;
  double cross_sum = 0.0;
  int same_count = 0;
  int cross_count = 0;
  const std::set<std::string> vehicles = {"car", "truck", "bus"};
  for (size_t a = 0; a < objects.size(); ++a) {
    const auto& la = objects[a]->As<ObjectAttributes>().label;
    EXPECT_NEAR(Norm(objects[a]->embedding), 1.0, 1e-5);
    // Prototypes do not depend on the world seed: the query vector of the
    // class finds the instances.
    EXPECT_GT(EmbeddingCosine(objects[a]->embedding, SyntheticClassEmbedding(la, kDimension)),
              0.85);
    for (size_t b = a + 1; b < objects.size(); ++b) {
      const auto& lb = objects[b]->As<ObjectAttributes>().label;
      const double cosine = EmbeddingCosine(objects[a]->embedding, objects[b]->embedding);
      if (la == lb) {
        min_same = std::min(min_same, cosine);
        same_sum += cosine;
        ++same_count;
      } else {
        cross_sum += cosine;
        ++cross_count;
        // A vehicle and a non-vehicle: classes of different groups.
        if ((vehicles.count(la) != 0) != (vehicles.count(lb) != 0)) {
          max_cross_group = std::max(max_cross_group, cosine);
        }
      }
    }
  }
  ASSERT_GT(same_count, 100);
  EXPECT_GT(same_sum / same_count, cross_sum / cross_count + 0.4);
  EXPECT_GT(min_same,
            max_cross_group);  // every same-class pair beats every vehicle/non-vehicle pair
}

TEST(GtSceneGraphDeterminismTest, SameInputsSameGraphWhateverTheThreads) {
  const Scene one("surround4", 1);
  const Scene two("surround4", 2);
  const std::string a = GraphJson(one.graph).dump();
  EXPECT_EQ(FirstDifference(a, GraphJson(two.graph).dump()), "");
  EXPECT_EQ(FirstDifference(a, GraphJson(BuildGroundTruthSceneGraph(*one.world, *one.drive, one.rig,
                                                                    one.options))
                                   .dump()),
            "");
  // Another seed: another graph (ids, embeddings).
  GtSceneGraphOptions other = one.options;
  other.seed = 8;
  EXPECT_NE(a,
            GraphJson(BuildGroundTruthSceneGraph(*one.world, *one.drive, one.rig, other)).dump());
}

TEST(GtSceneGraphLoopTest, TheDefaultDriveHasAnOppositeDirectionLoop) {
  SynthOptions synth;  // the default 300-frame drive
  const SynthOptions resolved = ResolveSynthSeeds(synth);
  const Rig rig = MakeRigPreset(resolved.rig);
  const SyntheticWorld world(resolved.world);
  const Drive drive(world.roads(), resolved.drive);
  GtSceneGraphOptions options;
  options.points_per_keyframe = 0;
  options.embedding_dimension = 0;
  GtSceneGraphStats stats;
  const SceneGraph graph = BuildGroundTruthSceneGraph(world, drive, rig, options, &stats);
  ASSERT_GT(stats.loops, 0u);
  EXPECT_EQ(stats.loops, graph.CountOfEdgeType(EdgeType::kLoop));
  // Every loop edge joins a keyframe to an earlier one within 4 m that was
  // driven at least 50 m before, with the exact relative pose.
  std::set<NodeId> sources;
  bool opposite = false;
  for (const auto& [key, edge] : graph.edges()) {
    if (edge.type != EdgeType::kLoop) continue;
    const auto& later = graph.GetNode(edge.source).As<KeyframeAttributes>();
    const auto& earlier = graph.GetNode(edge.target).As<KeyframeAttributes>();
    EXPECT_GT(later.frame_index, earlier.frame_index);
    const double separation = drive.frames()[later.frame_index].distance_m -
                              drive.frames()[earlier.frame_index].distance_m;
    EXPECT_GE(separation, 50.0);
    EXPECT_LE((later.map_from_body.translation - earlier.map_from_body.translation).norm(), 4.0);
    ASSERT_TRUE(edge.target_from_source);
    const Rigid3d recovered = earlier.map_from_body * *edge.target_from_source;
    EXPECT_LT((recovered.translation - later.map_from_body.translation).norm(), 1e-9);
    if (edge.metadata.at("rotation_deg").get<double>() > 135.0) opposite = true;
    EXPECT_TRUE(sources.insert(edge.source).second);  // one loop edge per keyframe
  }
  EXPECT_TRUE(opposite);  // the drive comes back down its first street the other way
  // And every keyframe that qualifies has one.
  const auto keyframes = graph.NodesOfType(NodeType::kKeyframe);
  for (const NodeId a : keyframes) {
    const auto& later = graph.GetNode(a).As<KeyframeAttributes>();
    bool qualifies = false;
    for (const NodeId b : keyframes) {
      const auto& earlier = graph.GetNode(b).As<KeyframeAttributes>();
      qualifies |=
          drive.frames()[later.frame_index].distance_m -
                  drive.frames()[earlier.frame_index].distance_m >=
              50.0 &&
          (later.map_from_body.translation - earlier.map_from_body.translation).norm() <= 4.0;
    }
    EXPECT_EQ(qualifies, sources.count(a) == 1) << later.frame_index;
  }
}

TEST(GtSceneGraphOptionsTest, BadOptionsNameTheField) {
  const auto message = [](const GtSceneGraphOptions& options) {
    try {
      options.Check();
    } catch (const InputError& error) {
      return std::string(error.what());
    }
    return std::string();
  };
  GtSceneGraphOptions options;
  EXPECT_EQ(message(options), "");
  options.keyframe_every = 0;
  EXPECT_NE(message(options).find("keyframe_every"), std::string::npos);
  options = {};
  options.points_per_keyframe = -1;
  EXPECT_NE(message(options).find("points_per_keyframe"), std::string::npos);
  options = {};
  options.embedding_dimension = 70000;
  EXPECT_NE(message(options).find("embedding_dimension"), std::string::npos);
  options = {};
  options.visibility.max_range_m = 0.0;
  EXPECT_NE(message(options).find("max_range_m"), std::string::npos);
  options = {};
  options.loop_radius_m = -1.0;
  EXPECT_NE(message(options).find("loop_radius_m"), std::string::npos);
}

TEST(GtSceneGraphNoEmbeddingsTest, DimensionZeroLeavesObjectsWithoutVectors) {
  testing::TempDir dir;
  SynthOptions synth;
  synth.drive.frames = 6;
  const SynthOptions resolved = ResolveSynthSeeds(synth);
  const Rig rig = MakeRigPreset(resolved.rig);
  const SyntheticWorld world(resolved.world);
  const Drive drive(world.roads(), resolved.drive);
  GtSceneGraphOptions options;
  options.embedding_dimension = 0;
  options.points_per_keyframe = 0;
  const SceneGraph graph = BuildGroundTruthSceneGraph(world, drive, rig, options);
  EXPECT_FALSE(graph.embedding_model());
  EXPECT_EQ(graph.CountOfType(NodeType::kPointChunk), 0u);
  EXPECT_EQ(graph.CountOfType(NodeType::kKeyframe), 2u);  // frames 0 and 5
  for (const NodeId id : graph.NodesOfType(NodeType::kObject)) {
    EXPECT_TRUE(graph.GetNode(id).embedding.empty());
  }
}

}  // namespace
}  // namespace mcoo::synthetic
