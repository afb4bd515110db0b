// Map store tests across real processes: a writer killed with SIGKILL in the
// middle of commits, and a reader following a writer in another process.
//
// The test binary doubles as the writer: started with MCOO_MAP_STORE_CHILD
// set, it commits versions instead of running tests (see RunChildIfAsked).

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <set>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "graph/scene/example_scene.h"
#include "graph/store/map_store.h"
#include "graph/store/record_codec.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "test_util.h"

namespace mcoo {
namespace {

constexpr const char* kChildVariable = "MCOO_MAP_STORE_CHILD";
constexpr NodeId kBigChunkId = 1'000'001;
constexpr NodeId kCounterId = 1'000'002;

// The graph every process commits as `version`: a fixed example scene, a
// chunk whose `points` points move with the version, and an object counting
// versions. Odd versions also drop one segment, so that deletions are
// exercised.
SceneGraph StateForVersion(uint64_t version, int points) {
  ExampleSceneOptions options;
  options.keyframes_per_session = 8;
  options.objects = 4;
  SceneGraph graph = MakeExampleScene(options);
  if (version % 2 == 1) graph.RemoveNode(graph.NodesOfType(NodeType::kSegment).front());
  PointChunkAttributes chunk;
  chunk.labels = {"v" + std::to_string(version)};
  chunk.points.resize(static_cast<size_t>(points));
  for (int i = 0; i < points; ++i) {
    MapPoint& point = chunk.points[static_cast<size_t>(i)];
    point.position = Eigen::Vector3f(static_cast<float>(version), static_cast<float>(i) * 0.01f,
                                     static_cast<float>((i * 7919 + version * 31) % 1000));
    point.label = 0;
    point.rgb = {static_cast<uint8_t>(version), static_cast<uint8_t>(i), 7};
  }
  graph.AddNode(Node(kBigChunkId, chunk));
  ObjectAttributes counter;
  counter.label = "counter";
  counter.observation_count = static_cast<int64_t>(version);
  graph.AddNode(Node(kCounterId, counter));
  return graph;
}

void ExpectVersionIntact(const MapStore& store, uint64_t version, int points) {
  const SceneGraph loaded = store.Load(version);
  const SceneGraph expected = StateForVersion(version, points);
  ASSERT_EQ(loaded.num_nodes(), expected.num_nodes()) << "version " << version;
  ASSERT_EQ(loaded.num_edges(), expected.num_edges()) << "version " << version;
  for (const auto& [id, node] : expected.nodes()) {
    const Node* other = loaded.FindNode(id);
    ASSERT_NE(other, nullptr) << "version " << version << " node " << id;
    ASSERT_EQ(store::EncodeNodeValue(*other), store::EncodeNodeValue(node))
        << "version " << version << " node " << id;
  }
  const VersionInfo info = store.GetVersionInfo(version);
  EXPECT_EQ(info.node_count, expected.num_nodes());
  EXPECT_EQ(info.command, "child");
}

// Child: "crash <dir> <points>" commits forever, announcing "begin N" before
// and "end N" after each commit on stdout; "write <dir> <points> <last>"
// commits up to version <last> with short pauses and exits 0.
int RunChild(const std::string& spec) {
  const std::vector<std::string> fields = SplitWhitespace(spec);
  if (fields.size() < 3) return 64;
  const std::string& mode = fields[0];
  const std::string& dir = fields[1];
  const int points = static_cast<int>(ParseInt(fields[2]).value_or(1000));
  try {
    auto store = MapStore::Open(dir, MapStore::WriteOptions());
    if (mode == "crash") {
      for (uint64_t version = store->latest_version() + 1;; ++version) {
        std::printf("begin %llu\n", static_cast<unsigned long long>(version));
        std::fflush(stdout);
        store->Commit(StateForVersion(version, points), {"child", "crash-writer"});
        std::printf("end %llu\n", static_cast<unsigned long long>(version));
        std::fflush(stdout);
      }
    }
    if (mode == "write" && fields.size() == 4) {
      const uint64_t last = static_cast<uint64_t>(ParseInt(fields[3]).value_or(0));
      for (uint64_t version = store->latest_version() + 1; version <= last; ++version) {
        store->Commit(StateForVersion(version, points), {"child", "writer"});
        std::this_thread::sleep_for(std::chrono::milliseconds(15));
      }
      return 0;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "child writer: %s\n", e.what());
    return 1;
  }
  return 64;
}

// Runs before main() when the binary was started as a child writer.
[[maybe_unused]] const bool kChildDone = [] {
  const char* spec = std::getenv(kChildVariable);
  if (spec == nullptr || *spec == '\0') return false;
  std::_Exit(RunChild(spec));
}();

// A child writer process with its stdout on a pipe.
class ChildWriter {
 public:
  explicit ChildWriter(const std::string& spec) {
    int fds[2];
    if (pipe(fds) != 0) throw std::runtime_error("pipe failed");
    pid_ = fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      dup2(fds[1], STDOUT_FILENO);
      close(fds[0]);
      close(fds[1]);
      setenv(kChildVariable, spec.c_str(), 1);
      const char* argv[] = {"map_store_process_test", nullptr};
      execv("/proc/self/exe", const_cast<char* const*>(argv));
      _exit(127);
    }
    close(fds[1]);
    out_ = fds[0];
  }
  ~ChildWriter() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      Wait();
    }
    if (out_ >= 0) close(out_);
  }

  // The next line from the child's stdout, or "" after `timeout_ms` or EOF.
  std::string ReadLine(int timeout_ms) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (true) {
      const size_t newline = buffer_.find('\n');
      if (newline != std::string::npos) {
        std::string line = buffer_.substr(0, newline);
        buffer_.erase(0, newline + 1);
        return line;
      }
      const int left = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                            deadline - std::chrono::steady_clock::now())
                                            .count());
      if (left <= 0) return "";
      pollfd descriptor{out_, POLLIN, 0};
      if (poll(&descriptor, 1, left) <= 0) return "";
      char chunk[256];
      const ssize_t got = read(out_, chunk, sizeof(chunk));
      if (got <= 0) return "";
      buffer_.append(chunk, static_cast<size_t>(got));
    }
  }

  void Kill() {
    kill(pid_, SIGKILL);
    Wait();
  }

  // The exit status (or 128 + signal).
  int Wait() {
    int status = 0;
    if (pid_ > 0) waitpid(pid_, &status, 0);
    pid_ = -1;
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
    return -1;
  }

 private:
  pid_t pid_ = -1;
  int out_ = -1;
  std::string buffer_;
};

TEST(MapStoreProcessTest, SigkillMidCommitLeavesThePreviousVersionIntact) {
  constexpr int kPoints = 60000;  // ~1.5 MB per version: commits take a while
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  MapStore::Create(path).reset();
  std::mt19937 random(5);
  uint64_t committed = 0;
  int killed_mid_commit = 0;
  for (int round = 0; round < 4; ++round) {
    uint64_t last_begun = 0;
    uint64_t last_ended = 0;
    {
      ChildWriter child("crash " + path + " " + std::to_string(kPoints));
      // Let it commit a few versions, then kill it right after it announces
      // the start of a commit (plus a random delay of up to 20 ms).
      const int commits_before_kill = 2 + round;
      while (true) {
        const std::string line = child.ReadLine(20000);
        ASSERT_FALSE(line.empty()) << "the child writer stopped talking";
        const auto fields = SplitWhitespace(line);
        ASSERT_EQ(fields.size(), 2u) << line;
        const uint64_t version = static_cast<uint64_t>(*ParseInt(fields[1]));
        if (fields[0] == "end") {
          last_ended = version;
          continue;
        }
        last_begun = version;
        if (static_cast<int>(last_begun - committed) > commits_before_kill) {
          std::this_thread::sleep_for(
              std::chrono::microseconds(std::uniform_int_distribution<int>(0, 20000)(random)));
          child.Kill();
          break;
        }
      }
      // What it announced before the kill landed: during the delay it may
      // have finished that commit and begun (or even finished) the next.
      while (true) {
        const std::string line = child.ReadLine(100);
        if (line.empty()) break;
        const uint64_t version = static_cast<uint64_t>(*ParseInt(SplitWhitespace(line)[1]));
        if (StartsWith(line, "end")) last_ended = version;
        if (StartsWith(line, "begin")) last_begun = version;
      }
    }
    // Reopen as the writer (recovers the log) and check every version.
    auto store = MapStore::Open(path, MapStore::WriteOptions());
    const uint64_t latest = store->latest_version();
    EXPECT_GE(latest, last_ended);
    EXPECT_LE(latest, last_begun);
    if (latest < last_begun) ++killed_mid_commit;
    EXPECT_EQ(store->Log().size(), latest);
    for (uint64_t version = committed + 1; version <= latest; ++version) {
      ExpectVersionIntact(*store, version, kPoints);
    }
    ExpectVersionIntact(*store, 1, kPoints);
    committed = latest;
  }
  // Most kills land inside a commit (between "begin" and the commit's end).
  std::fprintf(stderr, "[ info ] %d of 4 kills landed inside a commit\n", killed_mid_commit);
  EXPECT_GE(killed_mid_commit, 1);
  // The map still takes commits after the crashes.
  auto store = MapStore::Open(path, MapStore::WriteOptions());
  const SceneGraph next = StateForVersion(committed + 1, kPoints);
  EXPECT_EQ(store->Commit(next, {"child", "after"}), committed + 1);
}

TEST(MapStoreProcessTest, ReaderSeesVersionsCommittedByAnotherProcess) {
  constexpr int kPoints = 2000;
  constexpr uint64_t kLast = 25;
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  MapStore::Create(path)->Commit(StateForVersion(1, kPoints), {"child", "setup"});
  auto reader = MapStore::Open(path);
  ASSERT_EQ(reader->latest_version(), 1u);

  ChildWriter child("write " + path + " " + std::to_string(kPoints) + " " + std::to_string(kLast));
  std::set<uint64_t> seen;
  uint64_t previous = 1;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (reader->latest_version() < kLast && std::chrono::steady_clock::now() < deadline) {
    reader->Refresh();
    const uint64_t latest = reader->latest_version();
    ASSERT_GE(latest, previous);
    previous = latest;
    if (seen.insert(latest).second && latest > 1) {
      // A version seen while the writer is still going is complete.
      const SceneGraph graph = reader->Load(latest);
      ASSERT_EQ(graph.GetNode(kCounterId).As<ObjectAttributes>().observation_count,
                static_cast<int64_t>(latest));
      ASSERT_EQ(graph.num_nodes(), StateForVersion(latest, kPoints).num_nodes());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(child.Wait(), 0);
  reader->Refresh();
  ASSERT_EQ(reader->latest_version(), kLast);
  EXPECT_GE(seen.size(), 4u) << "the reader should see intermediate versions";
  ExpectVersionIntact(*reader, kLast, kPoints);
  ExpectVersionIntact(*reader, kLast / 2, kPoints);
  EXPECT_EQ(reader->Log().size(), kLast);
}

}  // namespace
}  // namespace mcoo
