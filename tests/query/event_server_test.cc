// The event-driven HTTP/1.1 front end on its own, with a small handler:
// raw sockets for what a well-behaved client never sends (malformed heads,
// pipelining, trickled bytes, over-long lines, chunked bodies, 100-continue,
// stalled requests), httplib::Client for the rest.

#include "query/event_server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <future>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <httplib.h>

namespace mcoo::query {
namespace {

using Clock = std::chrono::steady_clock;

// A gate the slow handler waits at until the test opens it.
struct Latch {
  std::mutex mutex;
  std::condition_variable wake;
  bool open = false;
  int waiting = 0;
  void Wait() {
    std::unique_lock<std::mutex> lock(mutex);
    ++waiting;
    wake.notify_all();
    wake.wait(lock, [this] { return open; });
  }
  void Open() {
    std::lock_guard<std::mutex> lock(mutex);
    open = true;
    wake.notify_all();
  }
  bool WaitForWaiters(int count) {
    std::unique_lock<std::mutex> lock(mutex);
    return wake.wait_for(lock, std::chrono::seconds(10), [&] { return waiting >= count; });
  }
};

class EventServerTest : public ::testing::Test {
 protected:
  void TearDown() override {
    latch_.Open();
    Stop();
  }

  void Start(EventServerOptions options = {}) {
    options.io_threads = options.io_threads > 0 ? options.io_threads : 1;
    server_ = std::make_unique<EventServer>(
        options,
        [this](const httplib::Request& req, httplib::Response& res, Clock::time_point) {
          Handle(req, res);
        },
        [](const httplib::Request& req) { return req.path == "/slow"; },
        [](int status, const std::string& message, httplib::Response& res) {
          res.set_content("{\"error\":" + std::to_string(status) + ",\"message\":\"" + message +
                              "\"}",
                          "application/json");
        });
    port_ = server_->Bind("127.0.0.1", 0);
    ASSERT_GT(port_, 0);
    thread_ = std::thread([this] { server_->Serve(); });
    const auto deadline = Clock::now() + std::chrono::seconds(10);
    while (!server_->running() && Clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    ASSERT_TRUE(server_->running());
  }

  void Stop() {
    if (server_) server_->Stop();
    if (thread_.joinable()) thread_.join();
  }

  void Handle(const httplib::Request& req, httplib::Response& res) {
    if (req.path == "/echo") {
      std::string text = req.method + " " + req.path + "\n";
      for (const auto& [name, value] : req.params) text += name + "=" + value + "\n";
      text += "X-Test: " + req.get_header_value("X-Test") + "\n";
      text += "body: " + req.body;
      res.set_content(text, "text/plain");
    } else if (req.path == "/slow") {
      latch_.Wait();
      res.set_content("slow done", "text/plain");
    } else if (req.path == "/stream") {
      auto released = released_;
      res.set_content_provider(
          kStreamBytes, "application/octet-stream",
          [](size_t offset, size_t length, httplib::DataSink& sink) {
            std::string chunk(length, '\0');
            for (size_t i = 0; i < length; ++i) chunk[i] = static_cast<char>('a' + (offset + i) % 26);
            return sink.write(chunk.data(), chunk.size());
          },
          [released](bool success) { released->store(success ? 1 : 2); });
    } else if (req.path == "/throw") {
      throw std::runtime_error("handler failed");
    } else {
      res.status = 404;
      res.set_content("no", "text/plain");
    }
  }

  // One raw connection.
  int Connect() const {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<uint16_t>(port_));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)), 0);
    return fd;
  }
  static void Send(int fd, const std::string& bytes) {
    size_t sent = 0;
    while (sent < bytes.size()) {
      const ssize_t n = ::send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return;
      sent += static_cast<size_t>(n);
    }
  }
  // Reads until `count` complete responses (by Content-Length) arrived, the
  // peer closed, or `timeout` passed.
  static std::string Read(int fd, int count = 1, std::chrono::milliseconds timeout =
                                                      std::chrono::milliseconds(5000)) {
    std::string data;
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      if (CountResponses(data) >= count) break;
      pollfd poll_fd{fd, POLLIN, 0};
      if (::poll(&poll_fd, 1, 50) <= 0) continue;
      char buffer[65536];
      const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
      if (n <= 0) break;
      data.append(buffer, static_cast<size_t>(n));
    }
    return data;
  }
  // Complete non-1xx responses at the start of `data`.
  static int CountResponses(const std::string& data) {
    int count = 0;
    size_t position = 0;
    for (;;) {
      const size_t end = data.find("\r\n\r\n", position);
      if (end == std::string::npos) return count;
      const std::string head = data.substr(position, end - position);
      size_t length = 0;
      const size_t field = head.find("Content-Length: ");
      if (field != std::string::npos) length = std::stoul(head.substr(field + 16));
      if (data.size() < end + 4 + length) return count;
      if (head.compare(0, 12, "HTTP/1.1 100") != 0) ++count;
      position = end + 4 + length;
    }
  }
  // True when the peer closes within `timeout` (reading and dropping data).
  static bool ClosedWithin(int fd, std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      pollfd poll_fd{fd, POLLIN, 0};
      if (::poll(&poll_fd, 1, 50) <= 0) continue;
      char buffer[4096];
      const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
      if (n <= 0) return true;
    }
    return false;
  }
  static int StatusOf(const std::string& response) {
    if (response.size() < 12 || response.compare(0, 9, "HTTP/1.1 ") != 0) return -1;
    return std::stoi(response.substr(9, 3));
  }
  // The server still answers a fresh, well-formed request.
  void ExpectServing() const {
    httplib::Client client("127.0.0.1", port_);
    const httplib::Result result = client.Get("/echo?alive=1");
    ASSERT_TRUE(result);
    EXPECT_EQ(result->status, 200);
  }

  static constexpr size_t kStreamBytes = 3 * 1000 * 1000 + 7;
  std::unique_ptr<EventServer> server_;
  std::thread thread_;
  int port_ = 0;
  Latch latch_;
  std::shared_ptr<std::atomic<int>> released_ = std::make_shared<std::atomic<int>>(0);
};

TEST_F(EventServerTest, ParsesParamsHeadersAndBodies) {
  Start();
  httplib::Client client("127.0.0.1", port_);
  client.set_default_headers({{"X-Test", "yes"}});
  const httplib::Result get = client.Get("/echo?a=1&b=x%20y+z&empty&a=2");
  ASSERT_TRUE(get);
  EXPECT_EQ(get->status, 200);
  EXPECT_EQ(get->get_header_value("Content-Type"), "text/plain");
  // (httplib's client sends '+' as %2B.)
  EXPECT_EQ(get->body, "GET /echo\na=1\na=2\nb=x y+z\nempty=\nX-Test: yes\nbody: ");
  const std::string large(200 * 1000, 'q');
  const httplib::Result post = client.Post("/echo", large, "text/plain");
  ASSERT_TRUE(post);
  EXPECT_EQ(post->body, "POST /echo\nX-Test: yes\nbody: " + large);
  // A percent-encoded path arrives decoded.
  const httplib::Result encoded = client.Get("/%65cho");
  ASSERT_TRUE(encoded);
  EXPECT_EQ(encoded->status, 200);

  // HEAD: GET's headers, no body; then '+' in a query is a space.
  const int fd = Connect();
  Send(fd, "HEAD /echo HTTP/1.1\r\nHost: x\r\n\r\n");
  const std::string head = Read(fd, 1, std::chrono::milliseconds(500));
  EXPECT_EQ(StatusOf(head), 200);
  // "GET /echo\nX-Test: \nbody: " is 25 bytes.
  EXPECT_NE(head.find("Content-Length: 25\r\n"), std::string::npos) << head;
  EXPECT_EQ(head.size(), head.find("\r\n\r\n") + 4) << head;
  Send(fd, "GET /echo?q=fire+hydrant%21 HTTP/1.1\r\nHost: x\r\n\r\n");
  const std::string plus = Read(fd, 1);
  EXPECT_NE(plus.find("q=fire hydrant!\n"), std::string::npos) << plus;
  ::close(fd);
}

TEST_F(EventServerTest, PipelinedAndTrickledRequestsAreAnsweredInOrder) {
  Start();
  const int fd = Connect();
  Send(fd,
       "GET /echo?n=1 HTTP/1.1\r\nHost: x\r\n\r\n"
       "POST /echo?n=2 HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\n\r\nhello"
       "GET /echo?n=3 HTTP/1.1\r\nHost: x\r\n\r\n");
  const std::string answers = Read(fd, 3);
  ASSERT_EQ(CountResponses(answers), 3) << answers;
  const size_t one = answers.find("n=1");
  const size_t two = answers.find("n=2");
  const size_t three = answers.find("n=3");
  EXPECT_LT(one, two);
  EXPECT_LT(two, three);
  EXPECT_NE(answers.find("body: hello"), std::string::npos);

  // One byte at a time, a leading empty line included.
  const std::string request = "\r\nGET /echo?n=4 HTTP/1.1\r\nHost: x\r\nX-Test: slowly\r\n\r\n";
  for (const char byte : request) {
    Send(fd, std::string(1, byte));
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  const std::string trickled = Read(fd, 1);
  EXPECT_EQ(StatusOf(trickled), 200) << trickled;
  EXPECT_NE(trickled.find("X-Test: slowly"), std::string::npos);
  ::close(fd);
}

TEST_F(EventServerTest, MalformedRequestsAreRefusedAndTheServerServesOn) {
  EventServerOptions options;
  options.max_body_bytes = 1000;
  options.max_uri_bytes = 256;
  options.max_header_bytes = 2048;
  Start(options);
  const std::string big_body(5000, 'b');
  const std::vector<std::pair<std::string, int>> cases = {
      {"GARBAGE\r\n\r\n", 400},
      {"GET /echo\r\n\r\n", 400},
      {"GET /echo HTTP/2.0\r\n\r\n", 505},
      {"GET echo HTTP/1.1\r\n\r\n", 400},
      {"G(T /echo HTTP/1.1\r\n\r\n", 400},
      {"GET /echo HTTP/1.1\r\nno colon here\r\n\r\n", 400},
      {"GET /echo HTTP/1.1\r\nBad Name: x\r\n\r\n", 400},
      {"POST /echo HTTP/1.1\r\nContent-Length: -4\r\n\r\n", 400},
      {"POST /echo HTTP/1.1\r\nContent-Length: 4\r\nContent-Length: 5\r\n\r\nabcde", 400},
      {"POST /echo HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n", 411},
      {"GET /echo HTTP/1.1\r\nExpect: teapot\r\n\r\n", 417},
      {"GET /" + std::string(400, 'u') + " HTTP/1.1\r\n\r\n", 414},
      {"GET /echo HTTP/1.1\r\nX-Big: " + std::string(4000, 'h') + "\r\n\r\n", 431},
      // The whole oversized body arrives: the answer must survive it.
      {"POST /echo HTTP/1.1\r\nContent-Length: 5000\r\n\r\n" + big_body, 413},
  };
  for (const auto& [request, status] : cases) {
    const int fd = Connect();
    Send(fd, request);
    const std::string answer = Read(fd, 1);
    EXPECT_EQ(StatusOf(answer), status) << request.substr(0, 60) << " -> " << answer;
    EXPECT_NE(answer.find("Connection: close"), std::string::npos) << answer;
    EXPECT_NE(answer.find("\"error\":" + std::to_string(status)), std::string::npos) << answer;
    EXPECT_TRUE(ClosedWithin(fd, std::chrono::milliseconds(3000))) << request.substr(0, 60);
    ::close(fd);
  }
  ExpectServing();

  // A handler's exception is a 500, and the connection goes on.
  httplib::Client client("127.0.0.1", port_);
  const httplib::Result failed = client.Get("/throw");
  ASSERT_TRUE(failed);
  EXPECT_EQ(failed->status, 500);
  EXPECT_NE(failed->body.find("handler failed"), std::string::npos);
  ExpectServing();
}

// Random bytes, random cuts of valid requests and half-closed sockets: every
// connection is answered or closed, none crashes or wedges the server.
TEST_F(EventServerTest, SurvivesGarbage) {
  EventServerOptions options;
  options.read_timeout_s = 1;
  options.max_body_bytes = 4096;
  Start(options);
  std::mt19937_64 rng(2024);
  const std::string valid =
      "POST /echo?x=1 HTTP/1.1\r\nHost: x\r\nContent-Length: 11\r\nX-Test: t\r\n\r\nhello world";
  for (int i = 0; i < 150; ++i) {
    const int fd = Connect();
    std::string bytes;
    switch (i % 3) {
      case 0: {  // random bytes
        std::uniform_int_distribution<int> byte(0, 255);
        const size_t length = 1 + rng() % 3000;
        for (size_t k = 0; k < length; ++k) bytes.push_back(static_cast<char>(byte(rng)));
        break;
      }
      case 1:  // a valid request cut anywhere
        bytes = valid.substr(0, rng() % valid.size());
        break;
      default: {  // a valid request with one byte replaced
        bytes = valid;
        bytes[rng() % bytes.size()] = static_cast<char>(rng() % 256);
        break;
      }
    }
    Send(fd, bytes);
    ::shutdown(fd, SHUT_WR);
    // Answered (any status) or closed, within the read timeout and linger.
    EXPECT_TRUE(ClosedWithin(fd, std::chrono::milliseconds(5000))) << i;
    ::close(fd);
  }
  ExpectServing();
  const auto deadline = Clock::now() + std::chrono::seconds(5);
  while (server_->open_connections() > 0 && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(server_->open_connections(), 0u);
}

TEST_F(EventServerTest, ExpectContinueIsAnswered) {
  Start();
  const int fd = Connect();
  Send(fd, "POST /echo HTTP/1.1\r\nHost: x\r\nExpect: 100-continue\r\nContent-Length: 5\r\n\r\n");
  std::string interim;
  const auto deadline = Clock::now() + std::chrono::seconds(5);
  while (interim.find("\r\n\r\n") == std::string::npos && Clock::now() < deadline) {
    char buffer[256];
    pollfd poll_fd{fd, POLLIN, 0};
    if (::poll(&poll_fd, 1, 50) <= 0) continue;
    const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
    if (n <= 0) break;
    interim.append(buffer, static_cast<size_t>(n));
  }
  EXPECT_EQ(interim, "HTTP/1.1 100 Continue\r\n\r\n");
  Send(fd, "hello");
  const std::string answer = Read(fd, 1);
  EXPECT_EQ(StatusOf(answer), 200) << answer;
  EXPECT_NE(answer.find("body: hello"), std::string::npos);
  ::close(fd);
}

// cpp-httplib's server gives each connection a thread until it closes; here
// one loop thread serves many more keep-alive connections than threads, and
// a slow request on the pool holds up none of them.
TEST_F(EventServerTest, ManyConnectionsAndSlowRequestsDoNotBlockOthers) {
  EventServerOptions options;
  options.io_threads = 1;
  options.worker_threads = 1;
  Start(options);
  const int slow = Connect();
  Send(slow, "GET /slow HTTP/1.1\r\nHost: x\r\n\r\n");
  ASSERT_TRUE(latch_.WaitForWaiters(1));

  std::vector<int> connections;
  for (int i = 0; i < 200; ++i) connections.push_back(Connect());
  for (int round = 0; round < 2; ++round) {
    for (size_t i = 0; i < connections.size(); ++i) {
      Send(connections[i], "GET /echo?c=" + std::to_string(i) + " HTTP/1.1\r\nHost: x\r\n\r\n");
    }
    for (size_t i = 0; i < connections.size(); ++i) {
      const std::string answer = Read(connections[i], 1);
      EXPECT_EQ(StatusOf(answer), 200) << i;
      EXPECT_NE(answer.find("c=" + std::to_string(i) + "\n"), std::string::npos) << i;
    }
  }
  EXPECT_GE(server_->open_connections(), 201u);
  // The slow one is still waiting; released, it answers.
  EXPECT_EQ(CountResponses(Read(slow, 1, std::chrono::milliseconds(100))), 0);
  latch_.Open();
  const std::string answer = Read(slow, 1);
  EXPECT_EQ(StatusOf(answer), 200);
  EXPECT_NE(answer.find("slow done"), std::string::npos);
  for (const int fd : connections) ::close(fd);
  ::close(slow);
}

TEST_F(EventServerTest, StreamedResponsesArriveWholeAndAreReleased) {
  Start();
  httplib::Client client("127.0.0.1", port_);
  const httplib::Result result = client.Get("/stream");
  ASSERT_TRUE(result);
  EXPECT_EQ(result->status, 200);
  ASSERT_EQ(result->body.size(), kStreamBytes);
  bool intact = true;
  for (size_t i = 0; i < kStreamBytes && intact; ++i) {
    intact = result->body[i] == static_cast<char>('a' + i % 26);
  }
  EXPECT_TRUE(intact);
  // The releaser ran, reporting success.
  const auto deadline = Clock::now() + std::chrono::seconds(5);
  while (released_->load() == 0 && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(released_->load(), 1);
  // HEAD announces the length and sends nothing.
  const httplib::Result head = client.Head("/stream");
  ASSERT_TRUE(head);
  EXPECT_EQ(head->get_header_value("Content-Length"), std::to_string(kStreamBytes));
  EXPECT_TRUE(head->body.empty());
}

TEST_F(EventServerTest, StalledAndIdleConnectionsAreClosed) {
  EventServerOptions options;
  options.read_timeout_s = 1;
  options.keep_alive_timeout_s = 1;
  Start(options);
  // A head that never completes (slowloris): 408, then closed.
  const int stalled = Connect();
  Send(stalled, "GET /echo HTTP/1.1\r\nHost: x\r\n");
  const std::string answer = Read(stalled, 1, std::chrono::milliseconds(4000));
  EXPECT_EQ(StatusOf(answer), 408) << answer;
  EXPECT_TRUE(ClosedWithin(stalled, std::chrono::milliseconds(3000)));
  ::close(stalled);
  // An idle keep-alive connection is closed without an answer.
  const int idle = Connect();
  Send(idle, "GET /echo HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(StatusOf(Read(idle, 1)), 200);
  EXPECT_TRUE(ClosedWithin(idle, std::chrono::milliseconds(4000)));
  ::close(idle);
  ExpectServing();
}

TEST_F(EventServerTest, ConnectionsBeyondTheLimitAreAnswered503) {
  EventServerOptions options;
  options.max_connections = 2;
  Start(options);
  std::vector<int> held;
  for (int i = 0; i < 2; ++i) {
    held.push_back(Connect());
    Send(held.back(), "GET /echo HTTP/1.1\r\nHost: x\r\n\r\n");
    EXPECT_EQ(StatusOf(Read(held.back(), 1)), 200);
  }
  const int extra = Connect();
  const std::string refused = Read(extra, 1);
  EXPECT_EQ(StatusOf(refused), 503) << refused;
  EXPECT_NE(refused.find("too many open connections"), std::string::npos);
  ::close(extra);
  ::close(held[0]);
  // Once one closes, a new connection is served again.
  const auto deadline = Clock::now() + std::chrono::seconds(5);
  while (server_->open_connections() > 1 && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ExpectServing();
  ::close(held[1]);
}

TEST_F(EventServerTest, ConnectionCloseAndHttp10AreHonoured) {
  Start();
  const int closing = Connect();
  Send(closing, "GET /echo HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  const std::string answer = Read(closing, 1);
  EXPECT_EQ(StatusOf(answer), 200);
  EXPECT_NE(answer.find("Connection: close"), std::string::npos);
  EXPECT_TRUE(ClosedWithin(closing, std::chrono::milliseconds(3000)));
  ::close(closing);
  const int old = Connect();
  Send(old, "GET /echo HTTP/1.0\r\n\r\n");
  EXPECT_EQ(StatusOf(Read(old, 1)), 200);
  EXPECT_TRUE(ClosedWithin(old, std::chrono::milliseconds(3000)));
  ::close(old);
  const int kept = Connect();
  Send(kept, "GET /echo HTTP/1.0\r\nConnection: keep-alive\r\n\r\n");
  EXPECT_EQ(StatusOf(Read(kept, 1)), 200);
  EXPECT_FALSE(ClosedWithin(kept, std::chrono::milliseconds(300)));
  ::close(kept);
}

TEST_F(EventServerTest, StopsWithOpenConnectionsAndSlowRequests) {
  Start();
  std::vector<int> connections;
  for (int i = 0; i < 20; ++i) connections.push_back(Connect());
  Send(connections[0], "GET /slow HTTP/1.1\r\nHost: x\r\n\r\n");
  ASSERT_TRUE(latch_.WaitForWaiters(1));
  std::thread release([this] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    latch_.Open();
  });
  Stop();
  release.join();
  EXPECT_FALSE(server_->running());
  for (const int fd : connections) {
    EXPECT_TRUE(ClosedWithin(fd, std::chrono::milliseconds(2000)));
    ::close(fd);
  }
  // Stop before Serve: Serve returns at once.
  EventServer idle({}, [](const httplib::Request&, httplib::Response&, Clock::time_point) {},
                   [](const httplib::Request&) { return false; },
                   [](int, const std::string&, httplib::Response&) {});
  idle.Bind("127.0.0.1", 0);
  idle.Stop();
  idle.Serve();
  EXPECT_FALSE(idle.running());
}

TEST(EventServerBindTest, LocalhostIsReachableOnIpv4AndBadHostsAreRefused) {
  const auto noop = [](const httplib::Request&, httplib::Response& res, Clock::time_point) {
    res.set_content("up", "text/plain");
  };
  const auto fast = [](const httplib::Request&) { return false; };
  const auto error = [](int, const std::string&, httplib::Response&) {};
  EventServer server({}, noop, fast, error);
  const int port = server.Bind("localhost", 0);
  ASSERT_GT(port, 0);
  EXPECT_THROW(server.Bind("localhost", 0), std::exception);  // bound already
  std::thread serving([&server] { server.Serve(); });
  httplib::Client client("127.0.0.1", port);
  const httplib::Result result = client.Get("/");
  ASSERT_TRUE(result);
  EXPECT_EQ(result->body, "up");
  server.Stop();
  serving.join();

  EventServer other({}, noop, fast, error);
  EXPECT_THROW(other.Bind("no-such-host.invalid", 0), std::exception);
  // The port of a running server is taken.
  EventServer first({}, noop, fast, error);
  const int taken = first.Bind("127.0.0.1", 0);
  EventServer second({}, noop, fast, error);
  EXPECT_THROW(second.Bind("127.0.0.1", taken), std::exception);
}

TEST(EventServerOptionsTest, CheckNamesTheBadField) {
  EXPECT_NO_THROW(EventServerOptions().Check());
  const auto expect_named = [](const EventServerOptions& options, const std::string& field) {
    try {
      options.Check();
      ADD_FAILURE() << field << " accepted";
    } catch (const std::exception& error) {
      EXPECT_NE(std::string(error.what()).find(field), std::string::npos) << error.what();
    }
  };
  EventServerOptions options;
  options.io_threads = 0;
  expect_named(options, "io_threads");
  options = {};
  options.max_header_bytes = 10;
  expect_named(options, "max_header_bytes");
  options = {};
  options.max_connections = 0;
  expect_named(options, "max_connections");
  options = {};
  options.listen_backlog = 70000;
  expect_named(options, "listen_backlog");
}

}  // namespace
}  // namespace mcoo::query
