// Query engine on the example scene, each answer checked against an
// independent brute-force computation written here.

#include "query/query_engine.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "graph/scene/example_scene.h"
#include "graph/util/error.h"
#include "query/text_match.h"
#include "test_util.h"

namespace mcoo::query {
namespace {

ExampleSceneOptions SceneOptions() {
  ExampleSceneOptions options;
  options.objects = 60;
  options.segments = 12;
  options.road_segments = 3;
  options.sessions = 2;
  options.keyframes_per_session = 30;
  options.points_per_keyframe = 5;
  return options;
}

class QueryEngineTest : public ::testing::Test {
 protected:
  QueryEngineTest()
      : graph_(std::make_shared<const SceneGraph>(MakeExampleScene(SceneOptions()))),
        engine_(graph_, 1) {}

  std::vector<NodeId> Objects() const { return graph_->NodesOfType(NodeType::kObject); }
  Eigen::Vector3d Center(NodeId id) const {
    return graph_->GetNode(id).As<ObjectAttributes>().center;
  }
  const std::string& Label(NodeId id) const {
    return graph_->GetNode(id).As<ObjectAttributes>().label;
  }
  static std::vector<NodeId> Ids(const std::vector<QueryHit>& hits) {
    std::vector<NodeId> ids;
    for (const QueryHit& hit : hits) ids.push_back(hit.node->id);
    return ids;
  }
  // Ids sorted by (key, id), the engines' tie-break.
  static std::vector<NodeId> SortedBy(std::vector<std::pair<double, NodeId>> keyed) {
    std::sort(keyed.begin(), keyed.end());
    std::vector<NodeId> ids;
    for (const auto& [key, id] : keyed) ids.push_back(id);
    return ids;
  }

  std::shared_ptr<const SceneGraph> graph_;
  QueryEngine engine_;
};

// Distance in the ground plane from p to a polyline (independent of the
// engine: parametric sampling would be too coarse, so the exact projection).
double PolylineDistance2d(const Eigen::Vector3d& p, const std::vector<Eigen::Vector3d>& line) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i + 1 < line.size(); ++i) {
    const Eigen::Vector2d a = line[i].head<2>();
    const Eigen::Vector2d b = line[i + 1].head<2>();
    const Eigen::Vector2d q = p.head<2>();
    double t = (q - a).dot(b - a) / (b - a).squaredNorm();
    t = std::max(0.0, std::min(1.0, t));
    best = std::min(best, (q - (a + t * (b - a))).norm());
  }
  return best;
}

TEST(TextMatchTest, SingularAndScores) {
  EXPECT_EQ(Singular("cars"), "car");
  EXPECT_EQ(Singular("buses"), "bus");
  EXPECT_EQ(Singular("bus"), "bus");
  EXPECT_EQ(Singular("benches"), "bench");
  EXPECT_EQ(Singular("people"), "person");
  EXPECT_EQ(Singular("trees"), "tree");
  EXPECT_EQ(Singular("glass"), "glass");
  EXPECT_EQ(LabelTokens("Fire  Hydrants!"), (std::vector<std::string>{"fire", "hydrant"}));
  EXPECT_DOUBLE_EQ(LabelMatchScore("fire hydrants", "fire hydrant"), 1.0);
  EXPECT_DOUBLE_EQ(LabelMatchScore("HYDRANT", "fire hydrant"), kSynonymWeight);
  EXPECT_DOUBLE_EQ(LabelMatchScore("automobile", "car"), kSynonymWeight);
  EXPECT_DOUBLE_EQ(LabelMatchScore("vehicles", "truck"), kSynonymWeight);
  EXPECT_DOUBLE_EQ(LabelMatchScore("vehicle", "bus"), kSynonymWeight);
  EXPECT_DOUBLE_EQ(LabelMatchScore("traffic", "traffic light"), 0.5);
  EXPECT_DOUBLE_EQ(LabelMatchScore("banana", "car"), 0.0);
  EXPECT_DOUBLE_EQ(LabelMatchScore("", "car"), 0.0);
  // Token sets: repeats count once; overlap over union.
  EXPECT_DOUBLE_EQ(LabelMatchScore("car car", "Car"), 1.0);
  EXPECT_DOUBLE_EQ(LabelMatchScore("red zorb ball", "zorb ball"), 2.0 / 3.0);
  // ... unless a synonym phrase inside the query matches better.
  EXPECT_DOUBLE_EQ(LabelMatchScore("red fire hydrant", "fire hydrant"), kSynonymWeight);
  EXPECT_DOUBLE_EQ(LabelMatchScore("traffic light pole", "traffic sign"), 1.0 / 4.0);
  EXPECT_EQ(LabelTokenSet("sign Traffic signs"), (std::vector<std::string>{"sign", "traffic"}));
  // One prepared query scores many labels, each as a fresh comparison.
  const LabelMatcher matcher("Fire Hydrants");
  EXPECT_DOUBLE_EQ(matcher.Score(LabelTokenSet("fire hydrant")), 1.0);
  EXPECT_DOUBLE_EQ(matcher.Score(LabelTokenSet("hydrant")), 0.5);
  EXPECT_DOUBLE_EQ(matcher.Score(LabelTokenSet("car")), 0.0);
  EXPECT_DOUBLE_EQ(matcher.Score({}), 0.0);
}

TEST_F(QueryEngineTest, NearestMatchesBruteForce) {
  const Eigen::Vector3d point(7.0, 3.0, 0.5);
  std::vector<std::pair<double, NodeId>> keyed;
  for (const NodeId id : Objects()) keyed.emplace_back((Center(id) - point).norm(), id);
  const std::vector<NodeId> expected = SortedBy(keyed);
  const std::vector<QueryHit> hits = engine_.Nearest(Anchor::Point(point), 7, {});
  ASSERT_EQ(hits.size(), 7u);
  EXPECT_EQ(Ids(hits), std::vector<NodeId>(expected.begin(), expected.begin() + 7));
  for (const QueryHit& hit : hits) {
    EXPECT_NEAR(*hit.distance_m, (Center(hit.node->id) - point).norm(), 1e-12);
  }
  // Anchored at a node: the node itself is not its own neighbour.
  const NodeId anchor = Objects()[10];
  const std::vector<QueryHit> around = engine_.Nearest(Anchor::Node(anchor), 3, {});
  ASSERT_EQ(around.size(), 3u);
  for (const QueryHit& hit : around) EXPECT_NE(hit.node->id, anchor);
  keyed.clear();
  for (const NodeId id : Objects()) {
    if (id != anchor) keyed.emplace_back((Center(id) - Center(anchor)).norm(), id);
  }
  const std::vector<NodeId> expected_around = SortedBy(keyed);
  EXPECT_EQ(Ids(around), std::vector<NodeId>(expected_around.begin(), expected_around.begin() + 3));
}

TEST_F(QueryEngineTest, WithinRadiusAndFiltersMatchBruteForce) {
  const Eigen::Vector3d point(12.0, 0.0, 1.0);
  const double radius = 9.0;
  QueryFilter filter;
  filter.labels = {"Trees", "car"};
  std::vector<std::pair<double, NodeId>> keyed;
  for (const NodeId id : Objects()) {
    const double d = (Center(id) - point).norm();
    if (d <= radius && (Label(id) == "tree" || Label(id) == "car")) keyed.emplace_back(d, id);
  }
  ASSERT_GE(keyed.size(), 2u);
  EXPECT_EQ(Ids(engine_.Within(Anchor::Point(point), radius, filter)), SortedBy(keyed));

  // Box filter through a listing.
  QueryFilter box_filter;
  box_filter.box = Box{Eigen::Vector3d(0.0, -10.0, 0.0), Eigen::Vector3d(15.0, 0.0, 5.0)};
  ListRequest list;
  list.type = NodeType::kObject;
  list.filter = box_filter;
  list.limit = 1000;
  std::vector<NodeId> expected;
  for (const NodeId id : Objects()) {
    const Eigen::Vector3d c = Center(id);
    if (c.x() >= 0 && c.x() <= 15 && c.y() >= -10 && c.y() <= 0 && c.z() >= 0 && c.z() <= 5) {
      expected.push_back(id);
    }
  }
  ASSERT_FALSE(expected.empty());
  const ListResponse page = engine_.List(list);
  EXPECT_EQ(Ids(page.hits), expected);
  EXPECT_EQ(page.total, expected.size());
}

TEST(QueryEngineSigmaTest, MaxSigmaKeepsObjectsKnownWellEnough) {
  // Four cars: centre sigmas 0.05 and 0.3 m, none, and a malformed one.
  auto graph = std::make_shared<SceneGraph>();
  IdGenerator ids(3);
  std::vector<NodeId> cars;
  const std::vector<nlohmann::json> metadata = {
      {{"centre_sigma_m", 0.05}}, {{"centre_sigma_m", 0.3}}, nullptr, {{"centre_sigma_m", "x"}}};
  for (size_t k = 0; k < metadata.size(); ++k) {
    ObjectAttributes car;
    car.label = "car";
    car.label_score = 0.9;
    car.center = Eigen::Vector3d(2.0 * static_cast<double>(k), 0.0, 0.0);
    Node node(graph->NewNodeId(ids), car);
    node.metadata = metadata[k];
    cars.push_back(node.id);
    graph->AddNode(std::move(node));
  }
  const QueryEngine engine(graph, 1);
  const auto found = [&](std::optional<double> max_sigma) {
    SearchRequest request;
    request.text = "car";
    request.filter.max_sigma_m = max_sigma;
    std::set<NodeId> hits;
    for (const QueryHit& hit : engine.Search(request).hits) hits.insert(hit.node->id);
    return hits;
  };
  EXPECT_EQ(found(std::nullopt).size(), 4u);
  EXPECT_EQ(found(0.1), std::set<NodeId>({cars[0]}));
  EXPECT_EQ(found(0.3), std::set<NodeId>({cars[0], cars[1]}));
  EXPECT_TRUE(found(0.0).empty());
  // Relations and listings filter alike.
  QueryFilter filter;
  filter.max_sigma_m = 1.0;
  std::vector<NodeId> within;
  for (const QueryHit& hit : engine.Within(Anchor::Point(Eigen::Vector3d::Zero()), 100.0, filter)) {
    within.push_back(hit.node->id);
  }
  EXPECT_EQ(within, std::vector<NodeId>({cars[0], cars[1]}));  // by distance
  ListRequest list;
  list.type = NodeType::kObject;
  list.filter = filter;
  EXPECT_EQ(engine.List(list).total, 2u);
  // Out of range: an error naming the field.
  for (const double bad : {-1.0, std::numeric_limits<double>::infinity()}) {
    filter.max_sigma_m = bad;
    try {
      engine.Within(Anchor::Point(Eigen::Vector3d::Zero()), 100.0, filter);
      ADD_FAILURE() << bad;
    } catch (const InputError& error) {
      EXPECT_NE(std::string(error.what()).find("max_sigma"), std::string::npos);
    }
  }
}

TEST_F(QueryEngineTest, OnRoadMatchesEdgesAndGeometry) {
  for (const double margin : {0.0, 2.0}) {
    for (const NodeId road : graph_->NodesOfType(NodeType::kRoadSegment)) {
      const auto& attributes = graph_->GetNode(road).As<RoadSegmentAttributes>();
      std::vector<std::pair<double, NodeId>> keyed;
      for (const NodeId id : Objects()) {
        const double d = PolylineDistance2d(Center(id), attributes.centerline);
        const bool edge = graph_->FindEdge({id, road, EdgeType::kObjectOnRoad}) != nullptr;
        if (edge || d <= attributes.width_m / 2 + margin) keyed.emplace_back(d, id);
      }
      ASSERT_FALSE(keyed.empty());
      const std::vector<QueryHit> hits = engine_.OnRoad(road, margin, {});
      EXPECT_EQ(Ids(hits), SortedBy(keyed)) << "road " << road << " margin " << margin;
    }
  }
  // Intersections: objects within radius + margin (none stands on one by
  // edge in the example scene).
  for (const NodeId junction : graph_->NodesOfType(NodeType::kIntersection)) {
    const auto& attributes = graph_->GetNode(junction).As<IntersectionAttributes>();
    std::vector<std::pair<double, NodeId>> keyed;
    for (const NodeId id : Objects()) {
      const double d = (Center(id).head<2>() - attributes.position.head<2>()).norm();
      if (d <= attributes.radius_m + 1.0) keyed.emplace_back(d, id);
    }
    EXPECT_EQ(Ids(engine_.OnRoad(junction, 1.0, {})), SortedBy(keyed));
  }
  // Segments stand on the road of their parent object.
  const NodeId road = graph_->NodesOfType(NodeType::kRoadSegment).front();
  for (const QueryHit& hit : engine_.OnRoad(road, 0.0, {}, SearchLayer::kSegment)) {
    const NodeId parent = *graph_->Parent(hit.node->id);
    const bool edge = graph_->FindEdge({parent, road, EdgeType::kObjectOnRoad}) != nullptr;
    EXPECT_TRUE(edge || *hit.distance_m <= 3.5);
  }
  EXPECT_THROW(engine_.OnRoad(Objects()[0], 0.0, {}), InputError);
  EXPECT_THROW(engine_.OnRoad(12345, 0.0, {}), NotFoundError);
}

TEST_F(QueryEngineTest, ClassNearMatchesBruteForce) {
  for (const double distance : {3.0, 8.0, 25.0}) {
    std::vector<std::pair<double, NodeId>> keyed;
    std::vector<NodeId> nearest_expected;
    for (const NodeId a : Objects()) {
      if (Label(a) != "car") continue;
      double best = std::numeric_limits<double>::infinity();
      for (const NodeId b : Objects()) {
        if (b != a && Label(b) == "tree") best = std::min(best, (Center(a) - Center(b)).norm());
      }
      if (best <= distance) keyed.emplace_back(best, a);
    }
    const std::vector<QueryHit> hits = engine_.ClassNear("cars", "tree", distance, {});
    EXPECT_EQ(Ids(hits), SortedBy(keyed)) << "distance " << distance;
    for (const QueryHit& hit : hits) {
      EXPECT_EQ(Label(hit.related), "tree");
      EXPECT_NEAR((Center(hit.related) - Center(hit.node->id)).norm(), *hit.distance_m, 1e-12);
    }
  }
  EXPECT_THROW(engine_.ClassNear("car", "tree", 0.0, {}), InputError);
}

TEST_F(QueryEngineTest, BetweenMatchesBruteForce) {
  const Eigen::Vector3d from(0.0, 0.0, 0.0);
  const Eigen::Vector3d to(30.0, 2.0, 0.0);
  const double width = 11.0;
  std::vector<std::pair<double, NodeId>> keyed;
  for (const NodeId id : Objects()) {
    const Eigen::Vector2d p = Center(id).head<2>();
    const Eigen::Vector2d a = from.head<2>();
    const Eigen::Vector2d d = to.head<2>() - a;
    const double t = (p - a).dot(d) / d.squaredNorm();
    const double offset = std::abs(d.x() * (p - a).y() - d.y() * (p - a).x()) / d.norm();
    if (t >= 0 && t <= 1 && offset <= width / 2) keyed.emplace_back(t, id);
  }
  ASSERT_GE(keyed.size(), 5u);
  const std::vector<QueryHit> hits =
      engine_.Between(Anchor::Point(from), Anchor::Point(to), width, {});
  EXPECT_EQ(Ids(hits), SortedBy(keyed));
  // Anchored at two objects: they are not in their own corridor.
  const NodeId a = Objects()[2];
  const NodeId b = Objects()[20];
  for (const QueryHit& hit : engine_.Between(Anchor::Node(a), Anchor::Node(b), 20.0, {})) {
    EXPECT_NE(hit.node->id, a);
    EXPECT_NE(hit.node->id, b);
    EXPECT_GE(*hit.along, 0.0);
    EXPECT_LE(*hit.along, 1.0);
  }
  EXPECT_THROW(engine_.Between(Anchor::Point(from), Anchor::Point(from), 1.0, {}), InputError);
}

TEST_F(QueryEngineTest, ListingPagesByCursorAndOffset) {
  // Objects (flat-table path), keyframes (unfiltered scan of the graph) and
  // the whole point layer, paged both ways.
  std::vector<NodeId> point_layer = graph_->NodesInLayer(Layer::kPoint);
  for (const auto& [type, layer, expected] :
       {std::make_tuple(std::optional<NodeType>(NodeType::kObject), std::optional<Layer>(),
                        Objects()),
        std::make_tuple(std::optional<NodeType>(NodeType::kKeyframe), std::optional<Layer>(),
                        graph_->NodesOfType(NodeType::kKeyframe)),
        std::make_tuple(std::optional<NodeType>(), std::optional<Layer>(Layer::kPoint),
                        point_layer)}) {
    const std::vector<NodeId>& all = expected;
    for (const bool by_cursor : {true, false}) {
      ListRequest request;
      request.type = type;
      request.layer = layer;
      request.limit = 7;
      std::vector<NodeId> seen;
      for (int page = 0; page < 100; ++page) {
        const ListResponse response = engine_.List(request);
        EXPECT_EQ(response.total, all.size());
        for (const QueryHit& hit : response.hits) seen.push_back(hit.node->id);
        if (response.next_after == kInvalidNodeId) break;
        EXPECT_EQ(response.hits.size(), 7u);
        if (by_cursor) {
          request.after = response.next_after;
        } else {
          request.offset = response.next_offset;
        }
      }
      EXPECT_EQ(seen, all);
    }
  }
  ListRequest session_filter;
  session_filter.type = NodeType::kKeyframe;
  const NodeId session = graph_->NodesOfType(NodeType::kSession)[1];
  session_filter.filter.session = graph_->GetNode(session).As<SessionAttributes>().name;
  session_filter.limit = 1000;
  const ListResponse keyframes = engine_.List(session_filter);
  EXPECT_EQ(keyframes.total, 30u);
  for (const QueryHit& hit : keyframes.hits) {
    EXPECT_EQ(hit.node->As<KeyframeAttributes>().session, session);
  }
  ListRequest too_big;
  too_big.limit = engine_.limits().max_page_size + 1;
  EXPECT_THROW(engine_.List(too_big), InputError);
  QueryFilter unknown_session;
  unknown_session.session = "nope";
  ListRequest bad;
  bad.filter = unknown_session;
  EXPECT_THROW(engine_.List(bad), NotFoundError);
}

// Cosine ranking of the layer's nodes against `query`, computed here.
std::vector<std::pair<double, NodeId>> ExactCosine(const SceneGraph& graph, NodeType type,
                                                   const std::vector<float>& query,
                                                   const std::string& label = "") {
  double norm = 0.0;
  for (const float v : query) norm += double{v} * v;
  norm = std::sqrt(norm);
  std::vector<std::pair<double, NodeId>> keyed;
  for (const NodeId id : graph.NodesOfType(type)) {
    const Node& node = graph.GetNode(id);
    if (!label.empty() && node.As<ObjectAttributes>().label != label) continue;
    double dot = 0.0;
    double own = 0.0;
    for (size_t i = 0; i < query.size(); ++i) {
      dot += double{node.embedding[i]} * query[i];
      own += double{node.embedding[i]} * node.embedding[i];
    }
    keyed.emplace_back(-dot / (norm * std::sqrt(own)), id);  // negated: ascending sort
  }
  std::sort(keyed.begin(), keyed.end());
  return keyed;
}

// Built indexes go to the cache folder and come back from it for the same
// embeddings; other embeddings get (and keep) their own; a damaged cache
// file is rebuilt.
TEST_F(QueryEngineTest, EmbeddingIndexCacheIsReusedForTheSameEmbeddings) {
  namespace fs = std::filesystem;
  testing::TempDir dir;
  const std::string cache = (dir / "cache").string();
  EmbeddingIndexOptions options;
  options.exact_below = 8;  // an HNSW graph for the 40 objects
  SearchRequest request;
  request.embedding = graph_->GetNode(Objects()[3]).embedding;
  request.k = 5;
  const auto answer = [&](const QueryEngine& engine) { return Ids(engine.Search(request).hits); };
  const auto cached = [&](const std::string& layer) {
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(cache)) {
      const std::string name = entry.path().filename().string();
      if (name.rfind(layer + "-", 0) == 0 && entry.path().extension() == ".idx") {
        files.push_back(entry.path());
      }
    }
    return files;
  };

  const QueryEngine first(graph_, 1, {}, options, cache);
  const std::vector<NodeId> expected = answer(first);
  ASSERT_EQ(expected.front(), Objects()[3]);
  ASSERT_EQ(cached("object").size(), 1u);
  const fs::path file = cached("object").front();
  EXPECT_TRUE(fs::exists(file.string() + ".hnsw"));
  const auto written = fs::last_write_time(file);

  // Same embeddings (a restart, or another version): loaded, not rebuilt.
  const QueryEngine second(graph_, 2, {}, options, cache);
  EXPECT_EQ(answer(second), expected);
  EXPECT_EQ(fs::last_write_time(file), written);
  EXPECT_EQ(cached("object").size(), 1u);

  // Changed embeddings: a new index replaces the old file.
  SceneGraph changed = *graph_;
  Node node = changed.GetNode(Objects()[0]);
  for (float& value : node.embedding) value = -value;
  changed.UpdateNode(node);
  const QueryEngine third(std::make_shared<const SceneGraph>(changed), 3, {}, options, cache);
  EXPECT_EQ(answer(third), expected);  // object 0 was not among them
  ASSERT_EQ(cached("object").size(), 1u);
  EXPECT_NE(cached("object").front(), file);

  // Other index options do not take a file built with different ones.
  EmbeddingIndexOptions kmeans = options;
  kmeans.algorithm = EmbeddingIndexAlgorithm::kKMeans;
  const QueryEngine fourth(graph_, 1, {}, kmeans, cache);
  EXPECT_EQ(answer(fourth).front(), Objects()[3]);

  // A damaged file is rebuilt (and rewritten).
  const fs::path kmeans_file = cached("object").front();
  testing::WriteFile(kmeans_file.string(), "MCOOEIX2 damaged");
  const QueryEngine fifth(graph_, 1, {}, kmeans, cache);
  EXPECT_EQ(answer(fifth), answer(fourth));
  EXPECT_NO_THROW(EmbeddingIndex::Load(kmeans_file.string()));

  // An unwritable cache only costs the saving.
  testing::WriteFile((dir / "file").string(), "not a folder");
  const QueryEngine unwritable(graph_, 1, {}, options, (dir / "file" / "cache").string());
  EXPECT_EQ(answer(unwritable), expected);
}

TEST_F(QueryEngineTest, EmbeddingSearchMatchesExactCosine) {
  std::vector<float> query = graph_->GetNode(Objects()[4]).embedding;
  for (size_t i = 0; i < query.size(); ++i) query[i] = 3.0f * query[i] + 0.05f * (i % 3);
  // Exact engine (40 < exact_below) and a FLANN engine (exact_below 8).
  EmbeddingIndexOptions flann;
  flann.exact_below = 8;
  const QueryEngine flann_engine(graph_, 1, {}, flann);
  for (const QueryEngine* engine : {static_cast<const QueryEngine*>(&engine_), &flann_engine}) {
    SearchRequest request;
    request.embedding = query;
    request.k = 10;
    const SearchResponse response = engine->Search(request);
    EXPECT_EQ(response.method, SearchMethod::kEmbedding);
    const auto expected = ExactCosine(*graph_, NodeType::kObject, query);
    ASSERT_EQ(response.hits.size(), 10u);
    for (size_t i = 0; i < 10; ++i) {
      EXPECT_EQ(response.hits[i].node->id, expected[i].second) << i;
      EXPECT_NEAR(*response.hits[i].score, -expected[i].first, 1e-5);
    }
    // With a label filter: the exact ranking among that class.
    request.filter.labels = {"bench"};
    const SearchResponse filtered = engine->Search(request);
    const auto expected_benches = ExactCosine(*graph_, NodeType::kObject, query, "bench");
    ASSERT_EQ(filtered.hits.size(), expected_benches.size());
    for (size_t i = 0; i < filtered.hits.size(); ++i) {
      EXPECT_EQ(filtered.hits[i].node->id, expected_benches[i].second);
    }
    // min_score drops the tail.
    request.filter = {};
    request.min_score = 0.5;
    for (const QueryHit& hit : engine->Search(request).hits) EXPECT_GE(*hit.score, 0.5);
  }
}

TEST_F(QueryEngineTest, EmbeddingSearchRefusesOtherModels) {
  SearchRequest request;
  request.embedding = std::vector<float>(8, 1.0f);  // the map's vectors are 16-d
  try {
    engine_.Search(request);
    FAIL() << "a wrong dimension was accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("16"), std::string::npos) << error.what();
  }
  request.embedding = std::vector<float>(16, 1.0f);
  request.model = "another-model";
  EXPECT_THROW(engine_.Search(request), InputError);
  request.model = "example-clip";
  EXPECT_NO_THROW(engine_.Search(request));
  request.embedding = std::vector<float>(16, 0.0f);
  EXPECT_THROW(engine_.Search(request), InputError);

  ExampleSceneOptions plain = SceneOptions();
  plain.embedding_dimension = 0;
  const QueryEngine no_embeddings(std::make_shared<const SceneGraph>(MakeExampleScene(plain)), 1);
  request.model.reset();
  request.embedding = std::vector<float>(16, 1.0f);
  EXPECT_THROW(no_embeddings.Search(request), InputError);
  request.embedding.clear();
  request.text = "car";
  EXPECT_EQ(no_embeddings.Search(request).method, SearchMethod::kLabel);
}

TEST_F(QueryEngineTest, TextSearchMatchesLabelsAndSynonyms) {
  SearchRequest request;
  request.text = "Cars";
  request.k = 1000;
  SearchResponse response = engine_.Search(request);
  EXPECT_EQ(response.method, SearchMethod::kLabel);
  std::set<NodeId> cars;
  for (const NodeId id : Objects()) {
    if (Label(id) == "car") cars.insert(id);
  }
  std::set<NodeId> found;
  for (const QueryHit& hit : response.hits) {
    found.insert(hit.node->id);
    EXPECT_DOUBLE_EQ(*hit.score, 1.0);
  }
  EXPECT_EQ(found, cars);
  // More confident labels first among equal scores.
  for (size_t i = 1; i < response.hits.size(); ++i) {
    EXPECT_GE(response.hits[i - 1].node->As<ObjectAttributes>().label_score,
              response.hits[i].node->As<ObjectAttributes>().label_score);
  }

  request.text = "automobile";
  response = engine_.Search(request);
  ASSERT_EQ(response.hits.size(), cars.size());
  EXPECT_DOUBLE_EQ(*response.hits[0].score, kSynonymWeight);

  // "traffic" overlaps two labels by one word of two: both, score 0.5.
  request.text = "traffic";
  response = engine_.Search(request);
  for (const QueryHit& hit : response.hits) {
    EXPECT_TRUE(Label(hit.node->id) == "traffic sign" || Label(hit.node->id) == "traffic light");
    EXPECT_DOUBLE_EQ(*hit.score, 0.5);
  }
  // "traffic light" ranks the exact label above the partial one.
  request.text = "traffic lights";
  response = engine_.Search(request);
  ASSERT_FALSE(response.hits.empty());
  EXPECT_EQ(Label(response.hits.front().node->id), "traffic light");
  EXPECT_EQ(Label(response.hits.back().node->id), "traffic sign");

  request.text = "cars";
  request.k = 3;
  EXPECT_EQ(engine_.Search(request).hits.size(), 3u);
  request.k = engine_.limits().max_k + 1;
  EXPECT_THROW(engine_.Search(request), InputError);
  request.k = 10;
  request.text = "";
  EXPECT_THROW(engine_.Search(request), InputError);
}

// Text search returns exactly the brute-force ranking (label score, then
// label confidence, then id) for every k, with and without a filter, also
// when two labels tie on score ("traffic": sign and light merge).
TEST_F(QueryEngineTest, TextSearchRankingMatchesBruteForce) {
  for (const std::string text : {"traffic", "car", "traffic lights", "tree"}) {
    for (const bool filtered : {false, true}) {
      std::vector<std::tuple<double, double, NodeId>> expected;
      for (const NodeId id : Objects()) {
        const double score = LabelMatchScore(text, Label(id));
        if (score <= 0.0) continue;
        if (filtered && Center(id).x() < 20.0) continue;
        expected.emplace_back(-score, -graph_->GetNode(id).As<ObjectAttributes>().label_score, id);
      }
      std::sort(expected.begin(), expected.end());
      ASSERT_FALSE(expected.empty()) << text;
      for (const size_t k : {size_t{1}, size_t{2}, size_t{5}, size_t{1000}}) {
        SearchRequest request;
        request.text = text;
        request.k = k;
        if (filtered) {
          request.filter.box =
              Box{Eigen::Vector3d(20.0, -1e6, -1e6), Eigen::Vector3d(1e6, 1e6, 1e6)};
        }
        const SearchResponse response = engine_.Search(request);
        ASSERT_EQ(response.hits.size(), std::min(k, expected.size())) << text << " k " << k;
        for (size_t i = 0; i < response.hits.size(); ++i) {
          EXPECT_EQ(response.hits[i].node->id, std::get<2>(expected[i]))
              << text << " k " << k << " filtered " << filtered << " rank " << i;
          EXPECT_DOUBLE_EQ(*response.hits[i].score, -std::get<0>(expected[i]));
        }
      }
    }
  }
}

// Concurrent first embedding searches: one builds the index, the others
// wait for it; all answer alike.
TEST_F(QueryEngineTest, ConcurrentFirstEmbeddingSearchesShareOneIndex) {
  const QueryEngine engine(graph_, 1);
  SearchRequest request;
  request.embedding = graph_->GetNode(Objects()[3]).embedding;
  request.k = 5;
  std::vector<std::vector<NodeId>> answers(4);
  std::vector<std::thread> threads;
  for (size_t i = 0; i < answers.size(); ++i) {
    threads.emplace_back([&, i] {
      const Deadline deadline = Deadline::After(std::chrono::seconds(60));
      answers[i] = Ids(engine.Search(request, deadline).hits);
    });
  }
  for (std::thread& thread : threads) thread.join();
  ASSERT_EQ(answers[0].size(), 5u);
  EXPECT_EQ(answers[0][0], Objects()[3]);
  for (const std::vector<NodeId>& answer : answers) EXPECT_EQ(answer, answers[0]);
}

TEST(QueryEngineSynonymTest, HydrantsAndVehicles) {
  SceneGraph graph;
  IdGenerator ids(7);
  const auto add = [&](const std::string& label, double x) {
    ObjectAttributes object;
    object.label = label;
    object.center = Eigen::Vector3d(x, 0, 0);
    return graph.AddNode(Node(graph.NewNodeId(ids), object)).id;
  };
  const NodeId hydrant = add("fire hydrant", 0);
  const NodeId truck = add("truck", 1);
  const NodeId bus = add("bus", 2);
  const NodeId car = add("car", 3);
  add("tree", 4);
  const QueryEngine engine(std::make_shared<const SceneGraph>(std::move(graph)), 1);
  SearchRequest request;
  request.text = "hydrants";
  SearchResponse response = engine.Search(request);
  ASSERT_EQ(response.hits.size(), 1u);
  EXPECT_EQ(response.hits[0].node->id, hydrant);
  request.text = "Vehicle";
  response = engine.Search(request);
  std::set<NodeId> found;
  for (const QueryHit& hit : response.hits) found.insert(hit.node->id);
  EXPECT_EQ(found, (std::set<NodeId>{truck, bus, car}));
}

TEST_F(QueryEngineTest, LookupGivesParentChildrenAndEdges) {
  const NodeId object = Objects()[3];
  const NodeDetails details = engine_.Lookup(object);
  EXPECT_EQ(details.node->id, object);
  ASSERT_NE(details.parent, nullptr);
  EXPECT_EQ(details.parent->id, *graph_->Parent(object));
  EXPECT_EQ(details.parent->type(), NodeType::kRoadSegment);
  EXPECT_EQ(details.children_total, graph_->Children(object).size());
  EXPECT_EQ(details.edges.size(), graph_->EdgesOf(object).size());
  EXPECT_THROW(engine_.Lookup(987654321), NotFoundError);

  QueryLimits limits;
  limits.max_children = 2;
  limits.max_edges = 3;
  const QueryEngine bounded(graph_, 1, limits);
  const NodeId environment = graph_->NodesOfType(NodeType::kEnvironment).front();
  const NodeDetails root = bounded.Lookup(environment);
  EXPECT_EQ(root.children.size(), 2u);
  EXPECT_EQ(root.children_total, graph_->Children(environment).size());
  EXPECT_GT(root.children_total, 2u);
  EXPECT_EQ(root.edges.size(), 3u);
  EXPECT_EQ(root.edges_total, graph_->EdgesOf(environment).size());
}

TEST(QueryLimitsTest, CheckNamesTheField) {
  QueryLimits limits;
  EXPECT_NO_THROW(limits.Check());
  limits.default_page_size = limits.max_page_size + 1;
  try {
    limits.Check();
    FAIL();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("default_page_size"), std::string::npos);
  }
}

// Every scan stops at an expired deadline (checked at the first of every
// 1024 steps), with
// an error naming the query; without one the same queries answer.
TEST(QueryEngineDeadlineTest, ExpiredDeadlineStopsScans) {
  ExampleSceneOptions options;
  options.objects = 6000;
  options.segments = 0;
  options.keyframes_per_session = 2;
  options.points_per_keyframe = 0;
  const QueryEngine engine(std::make_shared<const SceneGraph>(MakeExampleScene(options)), 1);
  const Deadline expired = Deadline::After(std::chrono::milliseconds(5),
                                           Deadline::Clock::now() - std::chrono::seconds(1));
  ASSERT_TRUE(expired.Expired());
  EXPECT_FALSE(Deadline().Expired());
  const Anchor origin = Anchor::Point(Eigen::Vector3d::Zero());
  const QueryFilter none;
  EXPECT_THROW(engine.ClassNear("car", "car", 1e4, none, SearchLayer::kObject, expired),
               DeadlineExceededError);
  EXPECT_THROW(engine.Within(origin, 1e5, none, SearchLayer::kObject, expired),
               DeadlineExceededError);
  EXPECT_THROW(engine.Nearest(origin, 5, none, SearchLayer::kObject, expired),
               DeadlineExceededError);
  ListRequest list;
  list.type = NodeType::kObject;
  EXPECT_THROW(engine.List(list, expired), DeadlineExceededError);
  try {
    engine.Between(origin, Anchor::Point(Eigen::Vector3d(1e4, 0, 0)), 1e4, none,
                   SearchLayer::kObject, expired);
    FAIL() << "no deadline error";
  } catch (const DeadlineExceededError& error) {
    EXPECT_NE(std::string(error.what()).find("between"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("5 ms"), std::string::npos) << error.what();
  }
  SearchRequest search;
  search.text = "car";
  search.filter.near = origin;
  search.filter.radius_m = 1e5;
  EXPECT_THROW(engine.Search(search, expired), DeadlineExceededError);
  // No deadline: the same queries answer.
  EXPECT_FALSE(engine.Search(search).hits.empty());
  EXPECT_EQ(engine.Nearest(origin, 5, none).size(), 5u);
  EXPECT_FALSE(engine.ClassNear("car", "car", 50.0, none).empty());
}

}  // namespace
}  // namespace mcoo::query
