// The HTTP server in-process on a free loopback port, driven by
// httplib::Client: every endpoint's happy path, bad input answered with JSON
// errors (and the server serving on), tokens, static-file confinement and
// versions committed while it runs.

#include "query/http_server.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <httplib.h>
#include <nlohmann/json.hpp>

#include "graph/scene/example_scene.h"
#include "graph/store/map_store.h"
#include "query/map_service.h"
#include "test_util.h"

namespace mcoo::query {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

ExampleSceneOptions SceneOptions() {
  ExampleSceneOptions options;
  options.objects = 30;
  options.segments = 6;
  options.road_segments = 2;
  options.keyframes_per_session = 20;
  options.points_per_keyframe = 10;
  return options;
}

class HttpServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    map_dir_ = (temp_ / "map").string();
    MapStoreOptions store_options = MapStore::WriteOptions();
    store_options.sync = false;
    writer_ = MapStore::Create(map_dir_, store_options);
    writer_->Commit(MakeExampleScene(SceneOptions()), {"synth", "example"});
    // Web root with a page, and a secret next to (outside) it.
    web_ = temp_ / "web";
    testing::WriteFile(web_ / "index.html", "<html>viewer</html>");
    testing::WriteFile(web_ / "js" / "app.js", "console.log(1);");
    testing::WriteFile(temp_ / "secret.txt", "top secret");
    fs::create_symlink(temp_ / "secret.txt", web_ / "link.txt");
    StartServer("");
  }

  void StartServer(const std::string& token, size_t max_body = 1 << 20) {
    server_.reset();
    token_ = token;
    MapServiceOptions service_options;
    service_options.refresh_interval_s = 0.0;
    HttpServerOptions options;
    options.port = 0;
    options.token = token;
    options.web_root = web_.string();
    options.max_body_bytes = max_body;
    options.threads = 4;
    options.access_log = false;
    server_ = std::make_unique<HttpServer>(MapService::Open(map_dir_, service_options), options);
    port_ = server_->Start();
    ASSERT_GT(port_, 0);
    client_ = std::make_unique<httplib::Client>("127.0.0.1", port_);
    client_->set_read_timeout(10, 0);
  }

  json GetJson(const std::string& path, int expected_status = 200) {
    const httplib::Result result = client_->Get(path.c_str());
    EXPECT_TRUE(result) << path;
    if (!result) return json();
    EXPECT_EQ(result->status, expected_status) << path << ": " << result->body;
    EXPECT_EQ(result->get_header_value("Content-Type"), "application/json; charset=utf-8") << path;
    return json::parse(result->body);
  }

  json PostJson(const std::string& path, const std::string& body, int expected_status = 200) {
    const httplib::Result result = client_->Post(path.c_str(), body, "application/json");
    EXPECT_TRUE(result) << path;
    if (!result) return json();
    EXPECT_EQ(result->status, expected_status) << path << ": " << result->body;
    return json::parse(result->body);
  }

  // An error answer has the documented shape, and the server still answers.
  void ExpectError(const json& answer, int status) {
    ASSERT_TRUE(answer.contains("error")) << answer.dump();
    EXPECT_EQ(answer["error"]["status"], status);
    EXPECT_TRUE(answer["error"]["code"].is_string());
    EXPECT_FALSE(answer["error"]["message"].get<std::string>().empty());
    httplib::Client fresh("127.0.0.1", port_);
    if (!token_.empty()) fresh.set_bearer_token_auth(token_);
    const httplib::Result health = fresh.Get("/api/v1/health");
    ASSERT_TRUE(health);
    EXPECT_EQ(health->status, 200);
  }

  NodeId FirstOfType(const std::string& type) {
    const json page = GetJson("/api/v1/nodes?type=" + type + "&limit=1");
    return page["nodes"][0]["id"].get<NodeId>();
  }

  testing::TempDir temp_;
  std::string map_dir_;
  fs::path web_;
  std::unique_ptr<MapStore> writer_;
  std::unique_ptr<HttpServer> server_;
  std::unique_ptr<httplib::Client> client_;
  std::string token_;
  int port_ = 0;
};

TEST_F(HttpServerTest, HealthMapAndOpenApi) {
  const json health = GetJson("/api/v1/health");
  EXPECT_EQ(health["status"], "ok");
  EXPECT_EQ(health["latest_version"], 1);

  const json map = GetJson("/api/v1/map");
  EXPECT_EQ(map["version"], 1);
  EXPECT_EQ(map["latest_version"], 1);
  EXPECT_EQ(map["embedding_model"]["name"], "example-clip");
  EXPECT_EQ(map["embedding_model"]["dimension"], 16);
  EXPECT_EQ(map["summary"]["node_types"]["object"], 30);
  EXPECT_EQ(map["versions"].size(), 1u);
  EXPECT_EQ(map["environment"]["name"], "example");
  size_t labelled = 0;
  for (const json& label : map["labels"]) {
    if (label["type"] == "object") labelled += label["count"].get<size_t>();
  }
  EXPECT_EQ(labelled, 30u);

  const json openapi = GetJson("/api/v1/openapi.json");
  EXPECT_EQ(openapi["openapi"].get<std::string>().substr(0, 2), "3.");
  for (const char* path :
       {"/health", "/map", "/nodes", "/nodes/{id}", "/search", "/query", "/export"}) {
    EXPECT_TRUE(openapi["paths"].contains(path)) << path;
  }
  EXPECT_TRUE(openapi["paths"]["/search"].contains("get"));
  EXPECT_TRUE(openapi["paths"]["/search"].contains("post"));
  EXPECT_TRUE(openapi["components"]["schemas"].contains("Error"));
}

// Browsers send Accept-Encoding: br; Debian's httplib would then compress
// JSON at its slowest brotli setting (seconds per large listing). Answers go
// out uncompressed.
TEST_F(HttpServerTest, JsonIsNotCompressedForBrowsers) {
  const httplib::Headers headers = {{"Accept-Encoding", "gzip, deflate, br"}};
  const httplib::Result result = client_->Get("/api/v1/nodes?limit=50", headers);
  ASSERT_TRUE(result);
  EXPECT_EQ(result->status, 200);
  EXPECT_EQ(result->get_header_value("Content-Encoding"), "");
  EXPECT_NO_THROW(json::parse(result->body));
}

TEST_F(HttpServerTest, NodesPageAndLookup) {
  std::vector<NodeId> seen;
  std::string path = "/api/v1/nodes?type=object&limit=8";
  for (int page = 0; page < 10; ++page) {
    const json answer = GetJson(path);
    EXPECT_EQ(answer["total"], 30);
    for (const json& node : answer["nodes"]) {
      EXPECT_EQ(node["type"], "object");
      EXPECT_TRUE(node["position"].is_array());
      seen.push_back(node["id"].get<NodeId>());
    }
    if (answer["next_cursor"].is_null()) break;
    path = "/api/v1/nodes?type=object&limit=8&cursor=" +
           std::to_string(answer["next_cursor"].get<NodeId>());
  }
  EXPECT_EQ(seen.size(), 30u);
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));

  const json with_attributes = GetJson("/api/v1/nodes?type=object&limit=2&attributes=true");
  EXPECT_TRUE(with_attributes["nodes"][0]["attributes"].contains("semi_axes"));

  const json node = GetJson("/api/v1/nodes/" + std::to_string(seen[0]));
  EXPECT_EQ(node["node"]["id"], seen[0]);
  EXPECT_EQ(node["node"]["type"], "object");
  EXPECT_EQ(node["parent"]["type"], "road_segment");
  EXPECT_FALSE(node["edges"].empty());
  EXPECT_EQ(node["edges_total"], node["edges"].size());
  EXPECT_FALSE(node["node"].contains("embedding"));
  const json with_embedding = GetJson("/api/v1/nodes/" + std::to_string(seen[0]) + "?embedding=1");
  EXPECT_EQ(with_embedding["node"]["embedding"].size(), 16u);

  ExpectError(GetJson("/api/v1/nodes/424242", 404), 404);
  ExpectError(GetJson("/api/v1/nodes/abc", 400), 400);
  ExpectError(GetJson("/api/v1/nodes?limit=100000", 400), 400);
  ExpectError(GetJson("/api/v1/nodes?layer=sky", 400), 400);
  ExpectError(GetJson("/api/v1/nodes?bogus=1", 400), 400);
}

TEST_F(HttpServerTest, SearchByTextAndEmbedding) {
  const json text = GetJson("/api/v1/search?q=cars&k=3");
  EXPECT_EQ(text["method"], "label");
  EXPECT_EQ(text["version"], 1);
  EXPECT_TRUE(text["took_ms"].is_number());
  ASSERT_EQ(text["results"].size(), 3u);
  for (const json& hit : text["results"]) {
    EXPECT_EQ(hit["label"], "car");
    EXPECT_EQ(hit["layer"], "object");
    EXPECT_DOUBLE_EQ(hit["score"].get<double>(), 1.0);
    EXPECT_EQ(hit["position"].size(), 3u);
  }
  const json posted = PostJson("/api/v1/search", R"({"text":"automobile","k":50})");
  EXPECT_EQ(posted["method"], "label");
  EXPECT_EQ(posted["results"].size(), 5u);  // 30 objects, 6 classes

  // Embedding of a node: it is its own best match.
  const NodeId id = FirstOfType("object");
  const json node = GetJson("/api/v1/nodes/" + std::to_string(id) + "?embedding=true");
  json body = {{"embedding", node["node"]["embedding"]}, {"k", 5}};
  const json by_vector = PostJson("/api/v1/search", body.dump());
  EXPECT_EQ(by_vector["method"], "embedding");
  EXPECT_EQ(by_vector["results"][0]["id"], id);
  EXPECT_NEAR(by_vector["results"][0]["score"].get<double>(), 1.0, 1e-5);

  // With filters in the body.
  body = {{"text", "tree"},
          {"k", 100},
          {"filters", {{"near", {{"point", {10.0, 0.0, 1.0}}}}, {"radius", 8.0}}}};
  for (const json& hit : PostJson("/api/v1/search", body.dump())["results"]) {
    const Eigen::Vector3d p(hit["position"][0], hit["position"][1], hit["position"][2]);
    EXPECT_LE((p - Eigen::Vector3d(10.0, 0.0, 1.0)).norm(), 8.0);
  }
  const json segments = GetJson("/api/v1/search?q=car&layer=segment");
  for (const json& hit : segments["results"]) EXPECT_EQ(hit["type"], "segment");

  // Bad input: every answer a JSON error, and the server keeps serving.
  ExpectError(PostJson("/api/v1/search", "{\"text\": \"car\",", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"({"text": 5})", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"({"text": "car", "k": "ten"})", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"({"text": "car", "k": -3})", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"({"text": "car", "k": 100000000})", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"({"text": "car", "colour": "red"})", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"([1, 2, 3])", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"({"embedding": [1, 2, 3]})", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"({"embedding": [1, "x"]})", 400), 400);
  ExpectError(PostJson("/api/v1/search", R"({"text": "car", "filters": {"road": 99}})", 404), 404);
  ExpectError(GetJson("/api/v1/search?k=5", 400), 400);
  ExpectError(GetJson("/api/v1/search?q=car&k=1e9", 400), 400);
  ExpectError(GetJson("/api/v1/search?q=car&version=7", 404), 404);
  // The centre-sigma filter: this map's objects carry no sigma, so none pass
  // (without it the same search finds cars); bad values are refused by name.
  EXPECT_FALSE(GetJson("/api/v1/search?q=car")["results"].empty());
  EXPECT_TRUE(GetJson("/api/v1/search?q=car&max_sigma=5")["results"].empty());
  EXPECT_TRUE(
      PostJson("/api/v1/search", R"({"text": "car", "filters": {"max_sigma": 5}})")["results"]
          .empty());
  for (const std::string& bad : {std::string("/api/v1/search?q=car&max_sigma=-1"),
                                 std::string("/api/v1/search?q=car&max_sigma=abc")}) {
    const json answer = GetJson(bad, 400);
    ExpectError(answer, 400);
    EXPECT_NE(answer["error"]["message"].get<std::string>().find("max_sigma"), std::string::npos)
        << bad;
  }
  ExpectError(PostJson("/api/v1/search", R"({"text": "car", "filters": {"max_sigma": "x"}})", 400),
              400);
  const json wrong_dimension = PostJson("/api/v1/search", R"({"embedding": [1, 2, 3]})", 400);
  EXPECT_NE(wrong_dimension["error"]["message"].get<std::string>().find("16"), std::string::npos);
}

TEST_F(HttpServerTest, RelationalQueries) {
  const json near =
      PostJson("/api/v1/query",
               R"({"relation":"near","anchor":[5,0,1],"radius":10,"filters":{"label":"car"}})");
  EXPECT_EQ(near["relation"], "near");
  double last = 0.0;
  for (const json& hit : near["results"]) {
    EXPECT_EQ(hit["label"], "car");
    EXPECT_LE(hit["distance"].get<double>(), 10.0);
    EXPECT_GE(hit["distance"].get<double>(), last);
    last = hit["distance"].get<double>();
  }
  const json nearest =
      PostJson("/api/v1/query", R"({"relation":"nearest","anchor":{"point":[0,0,0]},"k":4})");
  EXPECT_EQ(nearest["results"].size(), 4u);
  const NodeId road = FirstOfType("road_segment");
  const json on_road =
      PostJson("/api/v1/query", json({{"relation", "on_road"}, {"road", road}}).dump());
  EXPECT_FALSE(on_road["results"].empty());
  const json class_near =
      PostJson("/api/v1/query",
               R"({"relation":"class-near","label":"car","near_label":"tree","distance":20})");
  for (const json& hit : class_near["results"]) {
    EXPECT_EQ(hit["label"], "car");
    EXPECT_TRUE(hit.contains("related"));
  }
  const json between = PostJson(
      "/api/v1/query", R"({"relation":"between","from":[0,0,0],"to":[20,0,0],"width":12})");
  for (const json& hit : between["results"]) {
    EXPECT_GE(hit["along"].get<double>(), 0.0);
    EXPECT_LE(hit["along"].get<double>(), 1.0);
  }
  ExpectError(PostJson("/api/v1/query", R"({"relation":"teleport"})", 400), 400);
  ExpectError(PostJson("/api/v1/query", R"({"relation":"near","anchor":[1,2],"radius":3})", 400),
              400);
  ExpectError(PostJson("/api/v1/query", R"({"relation":"near","anchor":[1,2,3]})", 400), 400);
  ExpectError(PostJson("/api/v1/query", R"({"relation":"nearest","anchor":77,"k":3})", 404), 404);
  ExpectError(PostJson("/api/v1/query", R"({"relation":"near","anchor":[0,0,0],"radius":-1})", 400),
              400);
  ExpectError(PostJson("/api/v1/query", "", 400), 400);
  ExpectError(GetJson("/api/v1/query", 405), 405);
}

TEST_F(HttpServerTest, ExportStreamsFiles) {
  const httplib::Result json_export = client_->Get("/api/v1/export?format=json");
  ASSERT_TRUE(json_export);
  EXPECT_EQ(json_export->status, 200);
  EXPECT_EQ(json_export->get_header_value("Content-Type"), "application/json; charset=utf-8");
  const json document = json::parse(json_export->body);
  EXPECT_FALSE(document["nodes"].empty());

  const httplib::Result glb = client_->Get("/api/v1/export?format=glb&version=1");
  ASSERT_TRUE(glb);
  EXPECT_EQ(glb->status, 200);
  EXPECT_EQ(glb->get_header_value("Content-Type"), "model/gltf-binary");
  EXPECT_EQ(glb->body.substr(0, 4), "glTF");
  EXPECT_NE(glb->get_header_value("Content-Disposition").find("map-v1.glb"), std::string::npos);

  const httplib::Result ply = client_->Get("/api/v1/export?format=ply");
  ASSERT_TRUE(ply);
  EXPECT_EQ(ply->body.substr(0, 3), "ply");
  const httplib::Result tum = client_->Get("/api/v1/export?format=tum");
  ASSERT_TRUE(tum);
  EXPECT_EQ(tum->status, 200);
  EXPECT_EQ(tum->get_header_value("Content-Type").substr(0, 10), "text/plain");

  ExpectError(GetJson("/api/v1/export?format=doc", 400), 400);
  ExpectError(GetJson("/api/v1/export", 400), 400);
}

TEST_F(HttpServerTest, StaticFilesStayInsideTheWebRoot) {
  httplib::Result index = client_->Get("/");
  ASSERT_TRUE(index);
  EXPECT_EQ(index->status, 200);
  EXPECT_EQ(index->body, "<html>viewer</html>");
  EXPECT_EQ(index->get_header_value("Content-Type").substr(0, 9), "text/html");
  const httplib::Result script = client_->Get("/js/app.js");
  ASSERT_TRUE(script);
  EXPECT_EQ(script->status, 200);
  EXPECT_EQ(script->get_header_value("Content-Type"), "application/javascript; charset=utf-8");

  for (const char* path : {"/../secret.txt", "/%2e%2e/secret.txt", "/js/../../secret.txt",
                           "/js/%2E%2E/%2e%2e/secret.txt", "/link.txt", "/nope.html"}) {
    httplib::Client fresh("127.0.0.1", port_);
    const httplib::Result result = fresh.Get(path);
    ASSERT_TRUE(result) << path;
    EXPECT_TRUE(result->status == 403 || result->status == 404) << path << " " << result->status;
    EXPECT_EQ(result->body.find("top secret"), std::string::npos) << path;
    ExpectError(json::parse(result->body), result->status);
  }
  ExpectError(GetJson("/api/v1/teleport", 404), 404);
  ExpectError(GetJson("/api/v2/health", 404), 404);
}

TEST_F(HttpServerTest, OversizedBodiesAreRefused) {
  StartServer("", 1024);
  const std::string big = "{\"text\": \"" + std::string(4096, 'a') + "\"}";
  const httplib::Result result = client_->Post("/api/v1/search", big, "application/json");
  ASSERT_TRUE(result);
  EXPECT_EQ(result->status, 413);
  ExpectError(json::parse(result->body), 413);
  // The same client keeps working.
  EXPECT_EQ(PostJson("/api/v1/search", R"({"text":"car"})")["method"], "label");
}

TEST_F(HttpServerTest, BearerTokenIsCheckedOnEveryApiRequest) {
  StartServer("s3cret");
  ExpectError(GetJson("/api/v1/health", 401), 401);
  ExpectError(PostJson("/api/v1/search", R"({"text":"car"})", 401), 401);
  client_->set_bearer_token_auth("wrong");
  ExpectError(GetJson("/api/v1/map", 401), 401);
  client_->set_bearer_token_auth("s3cret");
  EXPECT_EQ(GetJson("/api/v1/health")["status"], "ok");
  EXPECT_EQ(PostJson("/api/v1/search", R"({"text":"car"})")["method"], "label");
  // Static files of the viewer load without the token.
  httplib::Client anonymous("127.0.0.1", port_);
  const httplib::Result index = anonymous.Get("/");
  ASSERT_TRUE(index);
  EXPECT_EQ(index->status, 200);
}

TEST_F(HttpServerTest, WrongMethodsAreAnswered405WithAllow) {
  struct Case {
    const char* method;
    const char* path;
    const char* allow;
  };
  for (const Case& item : {Case{"DELETE", "/api/v1/search", "GET, HEAD, POST"},
                           Case{"PUT", "/api/v1/nodes", "GET, HEAD"},
                           Case{"POST", "/api/v1/health", "GET, HEAD"},
                           Case{"GET", "/api/v1/query", "POST"},
                           Case{"POST", "/index.html", "GET, HEAD"}}) {
    httplib::Request request;
    request.method = item.method;
    request.path = item.path;
    const httplib::Result result = client_->send(request);
    ASSERT_TRUE(result) << item.method << " " << item.path;
    EXPECT_EQ(result->status, 405) << item.method << " " << item.path;
    EXPECT_EQ(result->get_header_value("Allow"), item.allow) << item.path;
    ExpectError(json::parse(result->body), 405);
  }
  // HEAD is GET without the body.
  const httplib::Result head = client_->Head("/api/v1/health");
  ASSERT_TRUE(head);
  EXPECT_EQ(head->status, 200);
  EXPECT_TRUE(head->body.empty());
  EXPECT_GT(std::stoul(head->get_header_value("Content-Length")), 10u);
}

// More keep-alive clients than worker threads are all served (connections
// cost no thread; with a thread per connection, the fifth client here
// would wait for a keep-alive timeout).
TEST_F(HttpServerTest, ManyKeepAliveClientsAreServedAtOnce) {
  std::vector<std::unique_ptr<httplib::Client>> clients;
  for (int i = 0; i < 40; ++i) {
    clients.push_back(std::make_unique<httplib::Client>("127.0.0.1", port_));
    clients.back()->set_keep_alive(true);
    clients.back()->set_read_timeout(10, 0);
  }
  for (int round = 0; round < 3; ++round) {
    for (auto& client : clients) {
      const httplib::Result result = client->Get("/api/v1/search?q=car&k=3");
      ASSERT_TRUE(result);
      EXPECT_EQ(result->status, 200);
    }
  }
}

TEST_F(HttpServerTest, NonLoopbackBindNeedsAToken) {
  HttpServerOptions options;
  options.host = "0.0.0.0";
  options.port = 0;
  HttpServer open(MapService::Open(map_dir_), options);
  EXPECT_THROW(open.Bind(), InputError);
  EXPECT_TRUE(IsLoopbackHost("127.0.0.1"));
  EXPECT_TRUE(IsLoopbackHost("127.4.5.6"));
  EXPECT_TRUE(IsLoopbackHost("::1"));
  EXPECT_TRUE(IsLoopbackHost("localhost"));
  EXPECT_FALSE(IsLoopbackHost("0.0.0.0"));
  EXPECT_FALSE(IsLoopbackHost("192.168.1.4"));
  EXPECT_FALSE(IsLoopbackHost("::"));
}

TEST_F(HttpServerTest, VersionsCommittedWhileServingBecomeVisible) {
  const size_t before = GetJson("/api/v1/search?q=car&k=100")["results"].size();
  SceneGraph graph = writer_->LoadLatest();
  IdGenerator ids(99);
  ObjectAttributes car;
  car.label = "car";
  car.center = Eigen::Vector3d(100.0, 0.0, 1.0);
  const NodeId added = graph.AddNode(Node(graph.NewNodeId(ids), car)).id;
  ASSERT_EQ(writer_->Commit(graph, {"edit"}), 2u);

  EXPECT_EQ(GetJson("/api/v1/health")["latest_version"], 2);
  const json latest = GetJson("/api/v1/search?q=car&k=100");
  EXPECT_EQ(latest["version"], 2);
  EXPECT_EQ(latest["results"].size(), before + 1);
  const json pinned = GetJson("/api/v1/search?q=car&k=100&version=1");
  EXPECT_EQ(pinned["version"], 1);
  EXPECT_EQ(pinned["results"].size(), before);
  EXPECT_EQ(GetJson("/api/v1/nodes/" + std::to_string(added))["node"]["id"], added);
  ExpectError(GetJson("/api/v1/nodes/" + std::to_string(added) + "?version=1", 404), 404);
  EXPECT_EQ(GetJson("/api/v1/map?version=1")["version"], 1);
}

TEST_F(HttpServerTest, ServiceWarmsUpAndCachesVersions) {
  MapServiceOptions options;
  options.warm_up = true;
  options.cached_versions = 1;
  auto service = MapService::Open(map_dir_, options);
  const auto engine = service->Engine();
  EXPECT_EQ(engine->version(), 1u);
  EXPECT_EQ(service->Engine(1).get(), engine.get());  // cached
  SearchRequest request;
  request.embedding = std::vector<float>(16, 0.25f);
  EXPECT_EQ(engine->Search(request).method, SearchMethod::kEmbedding);
  // Once both layers' indexes are built (WarmUp waits for the warm-up
  // thread's), embedding searches of this version no longer wait, so the
  // server answers them on its loops.
  engine->WarmUp();
  EXPECT_TRUE(engine->IndexesReady());
  EXPECT_TRUE(service->Ready(1, /*with_indexes=*/true));
  EXPECT_THROW(service->Engine(5), NotFoundError);
  MapServiceOptions cold_options;
  cold_options.warm_up = false;
  auto cold = MapService::Open(map_dir_, cold_options);
  EXPECT_FALSE(cold->Ready(1));  // not loaded
  const auto cold_engine = cold->Engine(1);
  EXPECT_TRUE(cold->Ready(1));
  EXPECT_FALSE(cold->Ready(1, /*with_indexes=*/true));  // loaded, no index yet
  EXPECT_FALSE(cold_engine->IndexesReady());
  cold_engine->WarmUp();
  EXPECT_TRUE(cold->Ready(1, /*with_indexes=*/true));
  options.cached_versions = 0;
  EXPECT_THROW(options.Check(), InputError);
}

TEST_F(HttpServerTest, ConcurrentLoadsOfOneVersionShareOneEngine) {
  writer_->Commit(MakeExampleScene(SceneOptions()), {"synth", "second"});
  MapServiceOptions options;
  options.refresh_interval_s = 0.0;
  auto service = MapService::Open(map_dir_, options);
  std::vector<std::shared_ptr<const QueryEngine>> engines(6);
  std::vector<std::thread> threads;
  for (size_t i = 0; i < engines.size(); ++i) {
    threads.emplace_back([&, i] { engines[i] = service->Engine(i % 2 == 0 ? 1 : 2); });
  }
  for (std::thread& thread : threads) thread.join();
  for (size_t i = 0; i < engines.size(); ++i) {
    ASSERT_NE(engines[i], nullptr);
    EXPECT_EQ(engines[i]->version(), i % 2 == 0 ? 1u : 2u);
    EXPECT_EQ(engines[i].get(), engines[i % 2].get()) << "version loaded twice";
  }
  // A failed load (no such version) leaves nothing pending behind it.
  EXPECT_THROW(service->Engine(7), NotFoundError);
  EXPECT_EQ(service->Engine(2).get(), engines[1].get());
}

// With a refresh interval the store is caught up by a background thread, so
// a version a writer commits becomes the latest without a request paying for
// the catch-up; a request naming a newer version catches up at once.
TEST_F(HttpServerTest, BackgroundRefreshPicksUpCommittedVersions) {
  MapServiceOptions options;
  options.refresh_interval_s = 0.05;
  auto service = MapService::Open(map_dir_, options);
  EXPECT_EQ(service->Latest(), 1u);
  writer_->Commit(MakeExampleScene(SceneOptions()), {"synth", "second"});
  const auto start = std::chrono::steady_clock::now();
  while (service->Latest() < 2 &&
         std::chrono::steady_clock::now() - start < std::chrono::seconds(10)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(service->Latest(), 2u);
  EXPECT_EQ(service->Engine()->version(), 2u);

  options.refresh_interval_s = 3600.0;  // the thread sleeps through the test
  auto slow = MapService::Open(map_dir_, options);
  writer_->Commit(MakeExampleScene(SceneOptions()), {"synth", "third"});
  EXPECT_EQ(slow->Latest(), 2u);            // not refreshed yet
  EXPECT_EQ(slow->Engine(3)->version(), 3u);  // named: caught up now
  EXPECT_EQ(slow->Latest(), 3u);
  EXPECT_THROW(slow->Engine(4), NotFoundError);
  // Destruction stops the sleeping thread at once.
  const auto before_stop = std::chrono::steady_clock::now();
  slow.reset();
  EXPECT_LT(std::chrono::steady_clock::now() - before_stop, std::chrono::seconds(5));
}

// A query that would scan for long is cut off at the server's compute
// deadline with a 503 JSON error; light queries on the same server pass.
TEST(HttpServerDeadlineTest, LongQueryAnswered503AndServerServesOn) {
  testing::TempDir temp;
  const std::string map_dir = (temp / "map").string();
  {
    MapStoreOptions store_options = MapStore::WriteOptions();
    store_options.sync = false;
    ExampleSceneOptions scene;
    scene.objects = 30000;
    scene.segments = 0;
    scene.keyframes_per_session = 2;
    scene.points_per_keyframe = 0;
    scene.embedding_dimension = 0;
    MapStore::Create(map_dir, store_options)->Commit(MakeExampleScene(scene), {"synth", "big"});
  }
  HttpServerOptions options;
  options.port = 0;
  options.threads = 2;
  options.access_log = false;
  options.request_deadline_ms = 1;
  HttpServer server(MapService::Open(map_dir), options);
  const int port = server.Start();
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(30, 0);
  // ~5000 cars, all in one 1 km grid cell: 2.5e7 distance evaluations.
  const json heavy = {{"relation", "class_near"},
                      {"label", "car"},
                      {"near_label", "car"},
                      {"distance", 1000.0}};
  const httplib::Result cut = client.Post("/api/v1/query", heavy.dump(), "application/json");
  ASSERT_TRUE(cut);
  EXPECT_EQ(cut->status, 503) << cut->body;
  const json error = json::parse(cut->body);
  EXPECT_EQ(error["error"]["code"], "deadline_exceeded");
  EXPECT_NE(error["error"]["message"].get<std::string>().find("1 ms"), std::string::npos);
  EXPECT_EQ(cut->get_header_value("Retry-After"), "1");
  const httplib::Result health = client.Get("/api/v1/health");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);

  // The same query with a generous deadline answers.
  server.Stop();
  options.request_deadline_ms = 600000;
  HttpServer patient(MapService::Open(map_dir), options);
  httplib::Client second("127.0.0.1", patient.Start());
  second.set_read_timeout(120, 0);
  const httplib::Result full = second.Post("/api/v1/query", heavy.dump(), "application/json");
  ASSERT_TRUE(full);
  EXPECT_EQ(full->status, 200) << full->body;
  EXPECT_GT(json::parse(full->body)["count"].get<int>(), 0);

  options.request_deadline_ms = 0;
  EXPECT_THROW(options.Check(), InputError);
}

// The listening socket queues --backlog pending connections, not the
// library's 5 (read back with iproute2's ss, which reports a listening
// socket's queue limit as Send-Q).
TEST_F(HttpServerTest, ListenBacklogIsWidened) {
  if (std::system("command -v ss >/dev/null 2>&1") != 0) GTEST_SKIP() << "ss (iproute2) absent";
  const auto send_q = [](int port) {
    const std::string command =
        "ss -Hltn 'sport = :" + std::to_string(port) + "' | awk '{print $3}'";
    FILE* pipe = popen(command.c_str(), "r");
    if (pipe == nullptr) return -1;
    int value = -1;
    if (std::fscanf(pipe, "%d", &value) != 1) value = -1;
    pclose(pipe);
    return value;
  };
  EXPECT_EQ(send_q(port_), HttpServerOptions().listen_backlog);

  HttpServerOptions options;
  options.port = 0;
  options.access_log = false;
  options.listen_backlog = 77;
  HttpServer narrow(MapService::Open(map_dir_), options);
  const int port = narrow.Start();
  EXPECT_EQ(send_q(port), 77);
  httplib::Client client("127.0.0.1", port);
  const httplib::Result health = client.Get("/api/v1/health");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);

  options.listen_backlog = 0;
  EXPECT_THROW(options.Check(), InputError);
  options.listen_backlog = 16;
  options.max_running_queries = -1;
  EXPECT_THROW(options.Check(), InputError);
}

}  // namespace
}  // namespace mcoo::query
