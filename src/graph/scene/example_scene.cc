#include "graph/scene/example_scene.h"

#include <cmath>
#include <random>

#include "graph/util/error.h"

namespace mcoo {
namespace {

constexpr TimestampNs kStartNs = 1'700'000'000'000'000'000;

// The road runs along x, gently curving in y.
Eigen::Vector3d RoadPoint(double s) { return Eigen::Vector3d(s, 2.0 * std::sin(0.05 * s), 0.0); }

std::vector<float> NoisyVector(const std::vector<float>& centre, double spread,
                               std::mt19937_64& random) {
  std::normal_distribution<double> normal(0.0, 1.0);
  const double scale = spread / std::sqrt(static_cast<double>(centre.size()));
  std::vector<float> vector(centre.size());
  double squared = 0.0;
  for (size_t i = 0; i < centre.size(); ++i) {
    const double value = centre[i] + scale * normal(random);
    vector[i] = static_cast<float>(value);
    squared += value * value;
  }
  const double inverse = 1.0 / std::sqrt(std::max(squared, 1e-30));
  for (float& value : vector) value = static_cast<float>(value * inverse);
  return vector;
}

std::vector<float> RandomUnitVector(int dimension, std::mt19937_64& random) {
  return NoisyVector(std::vector<float>(static_cast<size_t>(dimension), 0.0f), 1.0, random);
}

}  // namespace

void ExampleSceneOptions::Check() const {
  const auto require = [](bool ok, const char* field, const char* rule) {
    if (!ok) ThrowInputError(std::string("ExampleSceneOptions.") + field, rule);
  };
  require(sessions >= 1, "sessions", "must be >= 1");
  require(keyframes_per_session >= 2, "keyframes_per_session", "must be >= 2");
  require(road_segments >= 1, "road_segments", "must be >= 1");
  require(objects >= 0, "objects", "must be >= 0");
  require(segments >= 0, "segments", "must be >= 0");
  require(points_per_keyframe >= 0, "points_per_keyframe", "must be >= 0");
  require(embedding_dimension >= 0 && embedding_dimension <= 65536, "embedding_dimension",
          "must be in [0, 65536]");
}

const std::vector<std::string>& ExampleLabels() {
  static const std::vector<std::string> kLabels = {"car",    "tree",  "traffic sign",
                                                   "person", "bench", "traffic light"};
  return kLabels;
}

std::vector<float> ClusteredEmbeddings(size_t count, int dimension, int clusters, double spread,
                                       uint64_t seed) {
  std::mt19937_64 random(seed);
  // Two levels: a few class centres, and instance centres around them, so
  // that clusters are not equidistant (as with real image embeddings).
  const int classes = std::max(1, static_cast<int>(std::lround(std::sqrt(clusters))));
  std::vector<std::vector<float>> class_centres;
  class_centres.reserve(static_cast<size_t>(classes));
  for (int c = 0; c < classes; ++c) class_centres.push_back(RandomUnitVector(dimension, random));
  std::vector<std::vector<float>> centres;
  for (int c = 0; c < std::max(1, clusters); ++c) {
    centres.push_back(NoisyVector(class_centres[static_cast<size_t>(c % classes)], 1.0, random));
  }
  std::uniform_int_distribution<size_t> pick(0, centres.size() - 1);
  std::vector<float> vectors;
  vectors.reserve(count * static_cast<size_t>(dimension));
  for (size_t i = 0; i < count; ++i) {
    const std::vector<float> vector = NoisyVector(centres[pick(random)], spread, random);
    vectors.insert(vectors.end(), vector.begin(), vector.end());
  }
  return vectors;
}

SceneGraph MakeExampleScene(const ExampleSceneOptions& options) {
  options.Check();
  std::mt19937_64 random(options.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  IdGenerator ids(options.seed);
  SceneGraph graph;
  const std::vector<std::string>& labels = ExampleLabels();
  std::vector<std::vector<float>> label_centres;
  if (options.embedding_dimension > 0) {
    graph.SetEmbeddingModel({options.embedding_model, options.embedding_dimension});
    for (size_t i = 0; i < labels.size(); ++i) {
      label_centres.push_back(RandomUnitVector(options.embedding_dimension, random));
    }
  }
  const auto embedding_for = [&](size_t label) {
    return label_centres.empty() ? std::vector<float>()
                                 : NoisyVector(label_centres[label], 0.4, random);
  };

  Node environment(graph.NewNodeId(ids), EnvironmentAttributes{"example", "map"});
  environment.metadata = {{"generator", "MakeExampleScene"}, {"seed", options.seed}};
  const NodeId environment_id = graph.AddNode(environment).id;

  // Road: segments of equal length joined by intersections.
  const double road_length = static_cast<double>(options.keyframes_per_session + 4);
  const double segment_length = road_length / options.road_segments;
  std::vector<NodeId> roads;
  for (int r = 0; r < options.road_segments; ++r) {
    RoadSegmentAttributes road;
    road.name = "road " + std::to_string(r);
    road.width_m = 7.0;
    for (int k = 0; k <= 4; ++k) {
      road.centerline.push_back(RoadPoint(-2.0 + segment_length * (r + k / 4.0)));
    }
    roads.push_back(graph.AddNode(Node(graph.NewNodeId(ids), road)).id);
    graph.AddEdge(Edge(environment_id, roads.back(), EdgeType::kHierarchy));
  }
  for (int r = 0; r + 1 < options.road_segments; ++r) {
    IntersectionAttributes intersection;
    intersection.name = "intersection " + std::to_string(r);
    intersection.position = RoadPoint(-2.0 + segment_length * (r + 1));
    intersection.radius_m = 6.0;
    const NodeId id = graph.AddNode(Node(graph.NewNodeId(ids), intersection)).id;
    graph.AddEdge(Edge(environment_id, id, EdgeType::kHierarchy));
  }
  const auto road_at = [&](double s) {
    const int index =
        std::clamp(static_cast<int>((s + 2.0) / segment_length), 0, options.road_segments - 1);
    return roads[static_cast<size_t>(index)];
  };

  // Objects beside the road, children of the road segment they stand on.
  std::vector<NodeId> objects;
  std::vector<double> object_s;
  for (int o = 0; o < options.objects; ++o) {
    const size_t label = static_cast<size_t>(o) % labels.size();
    const double s = road_length * (o + 0.5) / std::max(1, options.objects) - 2.0;
    ObjectAttributes object;
    object.center = RoadPoint(s) + Eigen::Vector3d(0.0, (o % 2 == 0 ? 5.0 : -5.0), 1.0);
    object.semi_axes =
        Eigen::Vector3d(0.5 + unit(random), 0.4 + 0.5 * unit(random), 0.3 + unit(random));
    object.rotation =
        Eigen::Quaterniond(Eigen::AngleAxisd(unit(random) * 3.0, Eigen::Vector3d::UnitZ()));
    object.label = labels[label];
    object.label_score = 0.5 + 0.5 * unit(random);
    object.observation_count = 3 + o;
    object.first_seen_ns = kStartNs;
    object.last_seen_ns = kStartNs + 1'000'000'000;
    Node node(graph.NewNodeId(ids), object);
    node.embedding = embedding_for(label);
    node.metadata = {{"track", o}};
    const NodeId id = graph.AddNode(node).id;
    graph.AddEdge(Edge(road_at(s), id, EdgeType::kHierarchy));
    graph.AddEdge(Edge(id, road_at(s), EdgeType::kObjectOnRoad));
    if (!objects.empty()) {
      const double distance =
          (graph.GetNode(objects.back()).As<ObjectAttributes>().center - object.center).norm();
      graph.AddEdge(Edge(objects.back(), id, EdgeType::kObjectNearObject, distance));
    }
    objects.push_back(id);
    object_s.push_back(s);
  }

  // Segments: parts of objects, children of them.
  std::vector<NodeId> segments;
  for (int g = 0; g < options.segments; ++g) {
    SegmentAttributes segment;
    const size_t label = static_cast<size_t>(g) % labels.size();
    segment.label = labels[label];
    segment.label_score = 0.7;
    segment.center = objects.empty()
                         ? RoadPoint(g)
                         : graph.GetNode(objects[static_cast<size_t>(g) % objects.size()])
                               .As<ObjectAttributes>()
                               .center;
    segment.half_extent = Eigen::Vector3d(0.3, 0.3, 0.5);
    segment.observation_count = 2;
    segment.point_count = options.points_per_keyframe;
    Node node(graph.NewNodeId(ids), segment);
    node.embedding = embedding_for(label);
    const NodeId id = graph.AddNode(node).id;
    if (!objects.empty()) {
      graph.AddEdge(
          Edge(objects[static_cast<size_t>(g) % objects.size()], id, EdgeType::kHierarchy));
    }
    segments.push_back(id);
  }

  // Sessions of keyframes, each with its points.
  for (int session_index = 0; session_index < options.sessions; ++session_index) {
    SessionAttributes session;
    session.name = "session-" + std::to_string(session_index + 1);
    session.start_ns = kStartNs + session_index * 3'600'000'000'000LL;
    session.end_ns =
        session.start_ns + static_cast<TimestampNs>(options.keyframes_per_session) * 100'000'000;
    session.sequence = "example/" + session.name;
    session.rig = "surround4";
    const NodeId session_id = graph.AddNode(Node(graph.NewNodeId(ids), session)).id;
    graph.AddEdge(Edge(environment_id, session_id, EdgeType::kHierarchy));
    for (const NodeId object : objects) {
      auto node = graph.GetNode(object);
      if (node.As<ObjectAttributes>().session == kInvalidNodeId) {
        node.As<ObjectAttributes>().session = session_id;
        graph.UpdateNode(node);
      }
    }
    std::vector<NodeId> keyframes;
    for (int k = 0; k < options.keyframes_per_session; ++k) {
      const double s = k + 0.3 * session_index;
      KeyframeAttributes keyframe;
      const Eigen::Vector3d position = RoadPoint(s) + Eigen::Vector3d(0.0, 0.0, 1.5);
      const Eigen::Vector3d ahead = RoadPoint(s + 0.5) - RoadPoint(s);
      keyframe.map_from_body =
          Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(std::atan2(ahead.y(), ahead.x()),
                                                       Eigen::Vector3d::UnitZ())),
                  position);
      keyframe.timestamp_ns = session.start_ns + static_cast<TimestampNs>(k) * 100'000'000;
      keyframe.session = session_id;
      keyframe.frame_index = static_cast<int64_t>(k) * 5;
      const NodeId id = graph.AddNode(Node(graph.NewNodeId(ids), keyframe)).id;
      graph.AddEdge(Edge(session_id, id, EdgeType::kHierarchy));
      if (!keyframes.empty()) {
        Edge odometry(keyframes.back(), id, EdgeType::kOdometry);
        const Rigid3d& previous =
            graph.GetNode(keyframes.back()).As<KeyframeAttributes>().map_from_body;
        odometry.target_from_source = keyframe.map_from_body.Inverse() * previous;
        graph.AddEdge(odometry);
      }
      if (keyframes.size() >= 2) {
        graph.AddEdge(Edge(keyframes[keyframes.size() - 2], id, EdgeType::kCovisibility,
                           options.points_per_keyframe / 2.0));
      }
      // Observations of the objects within 8 m.
      for (size_t o = 0; o < objects.size(); ++o) {
        if (std::abs(object_s[o] - s) < 8.0) {
          graph.AddEdge(Edge(id, objects[o], EdgeType::kObservation, 1.0));
        }
      }
      if (options.points_per_keyframe > 0) {
        PointChunkAttributes chunk;
        chunk.keyframe = id;
        for (int p = 0; p < options.points_per_keyframe; ++p) {
          MapPoint point;
          const double side = p % 2 == 0 ? 6.0 : -6.0;
          point.position = (RoadPoint(s + 3.0 * unit(random)) +
                            Eigen::Vector3d(0.0, side + unit(random), 3.0 * unit(random)))
                               .cast<float>();
          const size_t label = static_cast<size_t>(p) % (labels.size() + 1);
          if (label < labels.size()) {
            point.label = chunk.LabelIndex(labels[label]);
            const auto colour = std::array<uint8_t, 3>{static_cast<uint8_t>(40 * label),
                                                       static_cast<uint8_t>(200 - 20 * label),
                                                       static_cast<uint8_t>(100 + 10 * label)};
            point.rgb = colour;
          }
          if (!segments.empty() && p % 3 == 0) {
            point.segment = segments[static_cast<size_t>(p / 3) % segments.size()];
          }
          chunk.points.push_back(point);
        }
        const NodeId chunk_id = graph.AddNode(Node(graph.NewNodeId(ids), chunk)).id;
        graph.AddEdge(Edge(id, chunk_id, EdgeType::kHierarchy));
      }
      keyframes.push_back(id);
    }
    // A loop closure from the last keyframe back to the first.
    Edge loop(keyframes.back(), keyframes.front(), EdgeType::kLoop);
    loop.target_from_source =
        graph.GetNode(keyframes.front()).As<KeyframeAttributes>().map_from_body.Inverse() *
        graph.GetNode(keyframes.back()).As<KeyframeAttributes>().map_from_body;
    loop.metadata = {{"inliers", 42}};
    graph.AddEdge(loop);
  }
  return graph;
}

}  // namespace mcoo
