// `mcoo query` in-process (local map and --server against a live server),
// and `mcoo serve` as a real process stopped by SIGTERM.

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli/cli_test_util.h"
#include "graph/scene/example_scene.h"
#include "graph/store/map_store.h"
#include "query/http_server.h"
#include "query/map_service.h"
#include "test_util.h"

// After Eigen: httplib.h pulls in <resolv.h>, whose `_res` macro breaks
// Eigen headers parsed after it.
#include <httplib.h>

namespace mcoo::cli {
namespace {

using nlohmann::json;

class QueryCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    map_ = (temp_ / "map").string();
    ExampleSceneOptions options;
    options.objects = 30;
    options.segments = 6;
    graph_ = MakeExampleScene(options);
    MapStoreOptions store_options = MapStore::WriteOptions();
    store_options.sync = false;
    MapStore::Create(map_, store_options)->Commit(graph_, {"synth", "example"});
  }

  json Json(const std::vector<std::string>& args) {
    const CliResult result = RunCli(args);
    EXPECT_EQ(result.code, 0) << result.err;
    return result.code == 0 ? json::parse(result.out) : json();
  }

  static std::vector<NodeId> Ids(const json& hits) {
    std::vector<NodeId> ids;
    for (const json& hit : hits) ids.push_back(hit["id"].get<NodeId>());
    return ids;
  }

  testing::TempDir temp_;
  std::string map_;
  SceneGraph graph_;
};

TEST_F(QueryCommandTest, TextSearchPrintsATableAndJson) {
  const CliResult table = RunCli({"query", "--map", map_, "cars", "--k", "3"});
  ASSERT_EQ(table.code, 0) << table.err;
  EXPECT_NE(table.out.find("label"), std::string::npos);
  EXPECT_NE(table.out.find("car"), std::string::npos);
  EXPECT_NE(table.out.find("3 results (method label"), std::string::npos) << table.out;

  const json answer = Json({"query", "--map", map_, "automobile", "--k", "50", "--json"});
  EXPECT_EQ(answer["method"], "label");
  EXPECT_EQ(answer["results"].size(), 5u);
  for (const json& hit : answer["results"]) EXPECT_EQ(hit["label"], "car");

  const json near = Json(
      {"query", "--map", map_, "tree", "--near=10,0,1", "--radius", "8", "--k", "100", "--json"});
  for (const json& hit : near["results"]) {
    const Eigen::Vector3d p(hit["position"][0], hit["position"][1], hit["position"][2]);
    EXPECT_LE((p - Eigen::Vector3d(10, 0, 1)).norm(), 8.0);
  }
  // --max-sigma: this map's objects carry no centre sigma, so none pass;
  // a negative bound is an error naming the filter.
  EXPECT_TRUE(Json({"query", "--map", map_, "automobile", "--max-sigma", "1", "--json"})["results"]
                  .empty());
  const CliResult negative = RunCli({"query", "--map", map_, "car", "--max-sigma", "-1"});
  EXPECT_EQ(negative.code, 1);
  EXPECT_NE(negative.err.find("max_sigma"), std::string::npos) << negative.err;
}

TEST_F(QueryCommandTest, EmbeddingFilesJsonAndPlainText) {
  const NodeId id = graph_.NodesOfType(NodeType::kObject)[7];
  const std::vector<float>& vector = graph_.GetNode(id).embedding;
  testing::WriteFile(temp_ / "query.json", json(vector).dump());
  std::string plain;
  for (const float value : vector) plain += std::to_string(value) + "\n";
  testing::WriteFile(temp_ / "query.txt", plain);
  for (const char* file : {"query.json", "query.txt"}) {
    const json answer = Json(
        {"query", "--map", map_, "--embedding", (temp_ / file).string(), "--k", "3", "--json"});
    EXPECT_EQ(answer["method"], "embedding");
    ASSERT_EQ(answer["results"].size(), 3u);
    EXPECT_EQ(answer["results"][0]["id"], id) << file;
  }
  testing::WriteFile(temp_ / "short.json", "[1, 2, 3]");
  const CliResult wrong =
      RunCli({"query", "--map", map_, "--embedding", (temp_ / "short.json").string()});
  EXPECT_EQ(wrong.code, 1);
  EXPECT_NE(wrong.err.find("16"), std::string::npos) << wrong.err;
  testing::WriteFile(temp_ / "bad.txt", "0.1 0.2 banana");
  EXPECT_EQ(RunCli({"query", "--map", map_, "--embedding", (temp_ / "bad.txt").string()}).code, 1);
}

TEST_F(QueryCommandTest, RelationsNodesAndListing) {
  const json nearest =
      Json({"query", "--map", map_, "--relation", "nearest", "--near=0,0,0", "--k", "4", "--json"});
  EXPECT_EQ(nearest["relation"], "nearest");
  EXPECT_EQ(nearest["results"].size(), 4u);
  const json near = Json({"query", "--map", map_, "--relation", "near", "--near=-1,0,0", "--radius",
                          "12", "--label", "car", "--json"});
  for (const json& hit : near["results"]) {
    EXPECT_EQ(hit["label"], "car");
    EXPECT_LE(hit["distance"].get<double>(), 12.0);
  }
  const std::string road = std::to_string(graph_.NodesOfType(NodeType::kRoadSegment)[0]);
  const json on_road =
      Json({"query", "--map", map_, "--relation", "on-road", "--road", road, "--json"});
  EXPECT_FALSE(on_road["results"].empty());
  const json class_near = Json({"query", "--map", map_, "--relation", "class-near", "--label",
                                "car", "--near-label", "tree", "--distance", "20", "--json"});
  EXPECT_FALSE(class_near["results"].empty());
  const CliResult between = RunCli({"query", "--map", map_, "--relation", "between", "--from",
                                    "0,0,0", "--to", "20,0,0", "--width", "12"});
  ASSERT_EQ(between.code, 0) << between.err;
  EXPECT_NE(between.out.find("along"), std::string::npos) << between.out;

  const std::string object = std::to_string(graph_.NodesOfType(NodeType::kObject)[0]);
  const CliResult node = RunCli({"query", "--map", map_, "--node", object});
  ASSERT_EQ(node.code, 0) << node.err;
  EXPECT_NE(node.out.find("parent"), std::string::npos);
  EXPECT_NE(node.out.find("road_segment"), std::string::npos);
  EXPECT_NE(node.out.find("object_on_road"), std::string::npos) << node.out;

  const CliResult list =
      RunCli({"query", "--map", map_, "--list", "--type", "object", "--limit", "5"});
  ASSERT_EQ(list.code, 0) << list.err;
  EXPECT_NE(list.out.find("5 of 30 nodes"), std::string::npos) << list.out;
  EXPECT_NE(list.out.find("--cursor"), std::string::npos);

  // Bad usage: one line, exit 1, naming the problem.
  const CliResult nothing = RunCli({"query", "--map", map_});
  EXPECT_EQ(nothing.code, 1);
  EXPECT_NE(nothing.err.find("TEXT"), std::string::npos) << nothing.err;
  EXPECT_EQ(RunCli({"query", "--map", map_, "car", "--version", "9"}).code, 1);
  EXPECT_EQ(RunCli({"query", "--map", map_, "--relation", "teleport"}).code, 1);
  EXPECT_EQ(RunCli({"query", "--map", map_, "--relation", "near", "--near", "1,2"}).code, 1);
  EXPECT_EQ(RunCli({"query", "--map", map_, "--node", "123"}).code, 1);
  EXPECT_EQ(RunCli({"query", "--map", (temp_ / "absent").string(), "car"}).code, 1);
}

TEST_F(QueryCommandTest, ServerModeAnswersLikeTheLocalMap) {
  query::HttpServerOptions options;
  options.port = 0;
  options.access_log = false;
  options.token = "t0ken";
  query::HttpServer server(query::MapService::Open(map_), options);
  const std::string url = "http://127.0.0.1:" + std::to_string(server.Start());
  const std::vector<std::vector<std::string>> requests = {
      {"query", "cars", "--k", "4"},
      {"query", "--relation", "nearest", "--near=3,1,0", "--k", "5"},
      {"query", "--relation", "class-near", "--label", "car", "--near-label", "tree", "--distance",
       "20"},
      {"query", "--list", "--type", "object", "--limit", "6", "--label", "tree"},
  };
  for (std::vector<std::string> request : requests) {
    std::vector<std::string> local = request;
    local.insert(local.end(), {"--map", map_, "--json"});
    request.insert(request.end(), {"--server", url, "--token", "t0ken", "--json"});
    const json local_answer = Json(local);
    const json remote_answer = Json(request);
    const char* key = local_answer.contains("nodes") ? "nodes" : "results";
    EXPECT_FALSE(local_answer[key].empty()) << request[1];
    EXPECT_EQ(Ids(remote_answer[key]), Ids(local_answer[key])) << request[1];
  }
  const std::string object = std::to_string(graph_.NodesOfType(NodeType::kObject)[2]);
  EXPECT_EQ(Json({"query", "--node", object, "--server", url, "--token", "t0ken",
                  "--json"})["node"]["id"],
            graph_.NodesOfType(NodeType::kObject)[2]);
  // The server's error comes back as the CLI's one-line error.
  const CliResult missing = RunCli({"query", "--node", "77", "--server", url, "--token", "t0ken"});
  EXPECT_EQ(missing.code, 1);
  EXPECT_NE(missing.err.find("404"), std::string::npos) << missing.err;
  const CliResult no_token = RunCli({"query", "car", "--server", url});
  EXPECT_EQ(no_token.code, 1);
  EXPECT_NE(no_token.err.find("401"), std::string::npos) << no_token.err;
  server.Stop();
  EXPECT_EQ(RunCli({"query", "car", "--server", url}).code, 1);
}

TEST_F(QueryCommandTest, ServeRefusesAnOpenBindWithoutAToken) {
  const CliResult result = RunCli({"serve", "--map", map_, "--host", "0.0.0.0", "--port", "0"});
  EXPECT_EQ(result.code, 1);
  EXPECT_NE(result.err.find("--token"), std::string::npos) << result.err;
  const CliResult index = RunCli({"serve", "--map", map_, "--port", "0", "--index", "annoy"});
  EXPECT_EQ(index.code, 1);
  EXPECT_NE(index.err.find("--index: must be hnsw, kmeans or kdtree"), std::string::npos)
      << index.err;
}

// The real binary: serves until SIGTERM, then exits 0.
TEST_F(QueryCommandTest, ServeStopsCleanlyOnSigterm) {
  int pipe_fds[2];
  ASSERT_EQ(pipe(pipe_fds), 0);
  const std::string binary = testing::McooBinary().string();
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    dup2(pipe_fds[1], STDOUT_FILENO);
    close(pipe_fds[0]);
    execl(binary.c_str(), binary.c_str(), "serve", "--map", map_.c_str(), "--port", "0", "--no-web",
          "--json", static_cast<char*>(nullptr));
    _exit(127);
  }
  close(pipe_fds[1]);
  // The first JSON document on stdout names the URL.
  std::string output;
  char buffer[256];
  while (output.find('}') == std::string::npos) {
    const ssize_t n = read(pipe_fds[0], buffer, sizeof(buffer));
    if (n <= 0) break;
    output.append(buffer, static_cast<size_t>(n));
  }
  const json started = json::parse(output.substr(0, output.find('}') + 1));
  const std::string url = started["url"];
  httplib::Client client(url);
  const httplib::Result health = client.Get("/api/v1/health");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  pid_t done = 0;
  while ((done = waitpid(pid, &status, WNOHANG)) == 0 &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (done == 0) kill(pid, SIGKILL);
  close(pipe_fds[0]);
  ASSERT_EQ(done, pid) << "mcoo serve did not stop on SIGTERM";
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

}  // namespace
}  // namespace mcoo::cli
