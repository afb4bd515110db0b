#include "query/event_server.h"

// Project headers first: <httplib.h> pulls in <resolv.h>, whose `_res`
// macro breaks Eigen headers included after it.
#include "graph/util/error.h"
#include "graph/util/string_util.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include <httplib.h>
#include <spdlog/spdlog.h>

namespace mcoo::query {
namespace {

using Clock = EventServer::Clock;

// A connection whose response ended with "close" keeps reading (and
// discarding) for this long after shutting down its sending side, so that
// the unread rest of a refused request does not turn the close into a reset
// that destroys the answer before the client reads it.
constexpr auto kLingerTime = std::chrono::seconds(2);
constexpr size_t kLingerBytes = 4 << 20;
// Bytes read per recv, and pulled from a content provider per step.
constexpr size_t kReadChunk = 64 * 1024;
constexpr size_t kStreamChunk = 256 * 1024;
// Most header lines in one request.
constexpr size_t kMaxHeaderLines = 128;

const char* ReasonPhrase(int status) {
  switch (status) {
    case 100: return "Continue";
    case 200: return "OK";
    case 201: return "Created";
    case 204: return "No Content";
    case 206: return "Partial Content";
    case 301: return "Moved Permanently";
    case 302: return "Found";
    case 304: return "Not Modified";
    case 400: return "Bad Request";
    case 401: return "Unauthorized";
    case 403: return "Forbidden";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    case 408: return "Request Timeout";
    case 411: return "Length Required";
    case 413: return "Payload Too Large";
    case 414: return "URI Too Long";
    case 416: return "Range Not Satisfiable";
    case 417: return "Expectation Failed";
    case 431: return "Request Header Fields Too Large";
    case 500: return "Internal Server Error";
    case 501: return "Not Implemented";
    case 503: return "Service Unavailable";
    case 505: return "HTTP Version Not Supported";
    default: return status < 400 ? "OK" : (status < 500 ? "Bad Request" : "Internal Server Error");
  }
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Percent-decoding; '+' is a space in query components only. A malformed
// escape is kept as it is (as browsers and cpp-httplib do).
std::string Decode(std::string_view text, bool plus_is_space) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '%' && i + 2 < text.size()) {
      const int high = HexValue(text[i + 1]);
      const int low = HexValue(text[i + 2]);
      if (high >= 0 && low >= 0) {
        out.push_back(static_cast<char>(high * 16 + low));
        i += 2;
        continue;
      }
    }
    out.push_back(plus_is_space && c == '+' ? ' ' : c);
  }
  return out;
}

void ParseQuery(std::string_view query, httplib::Params& params) {
  size_t start = 0;
  while (start <= query.size()) {
    size_t end = query.find('&', start);
    if (end == std::string_view::npos) end = query.size();
    const std::string_view pair = query.substr(start, end - start);
    if (!pair.empty()) {
      const size_t equals = pair.find('=');
      if (equals == std::string_view::npos) {
        params.emplace(Decode(pair, true), "");
      } else {
        params.emplace(Decode(pair.substr(0, equals), true), Decode(pair.substr(equals + 1), true));
      }
    }
    start = end + 1;
  }
}

bool IsTokenChar(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) != 0 ||
         std::strchr("!#$%&'*+-.^_`|~", c) != nullptr;
}

bool HasToken(const std::string& header, const std::string& token) {
  for (const std::string& part : Split(header, ',')) {
    if (ToLower(Trim(part)) == token) return true;
  }
  return false;
}

// Status line and headers of `response` with a body of `length` bytes. The
// front end writes Content-Length and Connection itself; header lines with
// line breaks are dropped.
std::string ResponseHead(const httplib::Response& response, size_t length, bool keep_alive) {
  std::string head = "HTTP/1.1 " + std::to_string(response.status) + " " +
                     ReasonPhrase(response.status) + "\r\n";
  for (const auto& [name, value] : response.headers) {
    if (name.find_first_of("\r\n") != std::string::npos ||
        value.find_first_of("\r\n") != std::string::npos) {
      continue;
    }
    const std::string lower = ToLower(name);
    if (lower == "content-length" || lower == "connection" || lower == "transfer-encoding") {
      continue;
    }
    head += name + ": " + value + "\r\n";
  }
  head += "Content-Length: " + std::to_string(length) + "\r\n";
  head += keep_alive ? "\r\n" : "Connection: close\r\n\r\n";
  return head;
}

class WorkerPool {
 public:
  void Start(int threads) {
    for (int i = 0; i < threads; ++i) {
      threads_.emplace_back([this] { Run(); });
    }
  }
  // Returns false once stopped.
  bool Submit(std::function<void()> task) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stopped_) return false;
      tasks_.push_back(std::move(task));
    }
    wake_.notify_one();
    return true;
  }
  // Lets running tasks finish, drops queued ones, joins.
  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopped_ = true;
      tasks_.clear();
    }
    wake_.notify_all();
    for (std::thread& thread : threads_) thread.join();
    threads_.clear();
  }

 private:
  void Run() {
    for (;;) {
      std::function<void()> task;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [this] { return stopped_ || !tasks_.empty(); });
        if (stopped_) return;
        task = std::move(tasks_.front());
        tasks_.pop_front();
      }
      task();
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> tasks_;
  std::vector<std::thread> threads_;
  bool stopped_ = false;
};

}  // namespace

void EventServerOptions::Check() const {
  const auto require = [](bool ok, const char* field, const std::string& rule) {
    if (!ok) ThrowInputError(std::string("EventServerOptions.") + field, rule);
  };
  require(io_threads >= 1 && io_threads <= 256, "io_threads", "must be in [1, 256]");
  require(worker_threads >= 1 && worker_threads <= 256, "worker_threads", "must be in [1, 256]");
  require(max_uri_bytes >= 64, "max_uri_bytes", "must be >= 64");
  require(max_header_bytes >= max_uri_bytes, "max_header_bytes", "must be >= max_uri_bytes");
  require(max_body_bytes >= 1, "max_body_bytes", "must be >= 1");
  require(read_timeout_s >= 1, "read_timeout_s", "must be >= 1");
  require(write_timeout_s >= 1, "write_timeout_s", "must be >= 1");
  require(keep_alive_timeout_s >= 1, "keep_alive_timeout_s", "must be >= 1");
  require(max_connections >= 1, "max_connections", "must be >= 1");
  require(listen_backlog >= 1 && listen_backlog <= 65535, "listen_backlog",
          "must be in [1, 65535]");
}

struct EventServer::Impl {
  enum class State {
    kReading,    // reading (or between) requests
    kWaiting,    // a slow request is with the pool
    kWriting,    // a response is being sent
    kLingering,  // sent a final response; discarding input until the peer closes
  };

  struct Loop;

  struct Connection {
    int fd = -1;
    Loop* loop = nullptr;
    std::string remote_ip;
    int remote_port = 0;
    State state = State::kReading;
    uint32_t events = 0;  // registered epoll interest
    bool registered = true;
    bool closed = false;
    bool peer_closed = false;
    // The peer hung up while its request was with the pool.
    bool abandoned = false;

    std::string in;
    // Head of the request being read, once complete.
    bool have_head = false;
    size_t head_bytes = 0;
    size_t body_bytes = 0;
    bool keep_alive = true;
    bool head_method = false;
    httplib::Request request;
    Clock::time_point request_began;
    bool request_started = false;
    size_t scanned = 0;  // bytes of `in` searched for the end of the head

    std::string out;
    size_t out_sent = 0;
    // A response with a content provider, being pulled in chunks.
    std::unique_ptr<httplib::Response> streaming;
    size_t stream_offset = 0;
    bool close_after = false;
    Clock::time_point last_progress;
    Clock::time_point linger_began;
    size_t lingered = 0;
  };

  struct Completion {
    Connection* connection;
    std::unique_ptr<httplib::Response> response;
    bool keep_alive;
    bool head_method;
  };

  struct Loop {
    int epoll = -1;
    int wake = -1;
    size_t index = 0;
    std::thread thread;
    std::unordered_map<Connection*, std::unique_ptr<Connection>> connections;
    std::vector<Connection*> to_close;
    std::atomic<size_t> count{0};
    std::mutex mutex;  // guards completions and incoming
    std::vector<Completion> completions;
    std::vector<std::pair<int, sockaddr_storage>> incoming;
    bool listening = false;
    Clock::time_point last_sweep = Clock::now();
  };

  EventServerOptions options;
  Handler handler;
  SlowPredicate is_slow;
  ErrorWriter write_error;
  int listen_fd = -1;
  std::vector<std::unique_ptr<Loop>> loops;
  WorkerPool pool;
  std::atomic<bool> stopping{false};
  std::atomic<bool> running{false};
  std::atomic<size_t> open{0};
  std::mutex serve_mutex;
  std::condition_variable serve_wake;
  std::atomic<bool> warned_fd_limit{false};

  // Loop thread functions.
  void RunLoop(Loop& loop);
  void Accept(Loop& loop);
  void Adopt(Loop& loop, int fd, const sockaddr_storage& address);
  void OnEvent(Connection& c, uint32_t events, Clock::time_point now);
  void Drive(Connection& c, Clock::time_point now);
  // Parses the next request out of c.in: 1 ready, 0 incomplete, -1 refused
  // (an error response is queued).
  int Parse(Connection& c, Clock::time_point now);
  void Refuse(Connection& c, int status, const std::string& message);
  void Dispatch(Connection& c, Clock::time_point now);
  void Queue(Connection& c, httplib::Response response, bool keep_alive, bool head_method);
  // Sends what is queued; true when everything went and the connection can
  // read its next request.
  bool Flush(Connection& c, Clock::time_point now);
  void SetEvents(Connection& c, uint32_t events);
  void Close(Connection& c);
  void Reap(Loop& loop);
  void Sweep(Loop& loop, Clock::time_point now);
  void TakeMail(Loop& loop, Clock::time_point now);
};

void EventServer::Impl::SetEvents(Connection& c, uint32_t events) {
  if (c.closed || !c.registered || c.events == events) return;
  epoll_event event{};
  event.events = events;
  event.data.ptr = &c;
  if (epoll_ctl(c.loop->epoll, EPOLL_CTL_MOD, c.fd, &event) == 0) c.events = events;
}

void EventServer::Impl::Close(Connection& c) {
  if (c.closed) return;
  c.closed = true;
  if (c.registered) epoll_ctl(c.loop->epoll, EPOLL_CTL_DEL, c.fd, nullptr);
  c.registered = false;
  // The descriptor itself closes in Reap, after this batch of events, so
  // that its number is not reused while events for it may still be queued.
  c.loop->to_close.push_back(&c);
}

void EventServer::Impl::Reap(Loop& loop) {
  for (Connection* c : loop.to_close) {
    ::close(c->fd);
    loop.connections.erase(c);
    loop.count.fetch_sub(1);
    open.fetch_sub(1);
  }
  loop.to_close.clear();
}

void EventServer::Impl::Refuse(Connection& c, int status, const std::string& message) {
  httplib::Response response;
  try {
    write_error(status, message, response);
  } catch (...) {
    response.status = status;
    response.set_content(message, "text/plain; charset=utf-8");
  }
  response.status = status;
  c.have_head = false;
  c.in.clear();
  c.scanned = 0;
  Queue(c, std::move(response), /*keep_alive=*/false, /*head_method=*/false);
}

int EventServer::Impl::Parse(Connection& c, Clock::time_point now) {
  if (!c.have_head) {
    // Empty lines before a request are ignored (RFC 9112 2.2).
    size_t skip = 0;
    while (skip + 1 < c.in.size() && c.in[skip] == '\r' && c.in[skip + 1] == '\n') skip += 2;
    if (skip > 0) {
      c.in.erase(0, skip);
      c.scanned = 0;
    }
    if (c.in.empty()) {
      c.request_started = false;
      return 0;
    }
    if (!c.request_started) {
      c.request_started = true;
      c.request_began = now;
    }
    // Resume the search where the last one ended: a head trickling in a
    // byte at a time must not cost quadratic time.
    const size_t end = c.in.find("\r\n\r\n", c.scanned > 3 ? c.scanned - 3 : 0);
    c.scanned = c.in.size();
    const size_t line_end = c.in.find("\r\n");
    if ((line_end == std::string::npos && c.in.size() > options.max_uri_bytes) ||
        (line_end != std::string::npos && line_end > options.max_uri_bytes)) {
      Refuse(c, 414, "request line longer than " + std::to_string(options.max_uri_bytes) +
                         " bytes");
      return -1;
    }
    if (end == std::string::npos) {
      if (c.in.size() > options.max_header_bytes) {
        Refuse(c, 431, "request head longer than " + std::to_string(options.max_header_bytes) +
                           " bytes");
        return -1;
      }
      return 0;
    }
    if (end + 4 > options.max_header_bytes) {
      Refuse(c, 431,
             "request head longer than " + std::to_string(options.max_header_bytes) + " bytes");
      return -1;
    }
    // Request line: METHOD SP target SP HTTP/1.x
    const std::string_view head(c.in.data(), end);
    const std::string_view line = head.substr(0, line_end);
    const size_t first = line.find(' ');
    const size_t second = first == std::string_view::npos ? first : line.find(' ', first + 1);
    if (first == std::string_view::npos || second == std::string_view::npos ||
        line.find(' ', second + 1) != std::string_view::npos || first == 0) {
      Refuse(c, 400, "malformed request line");
      return -1;
    }
    const std::string_view method = line.substr(0, first);
    const std::string_view target = line.substr(first + 1, second - first - 1);
    const std::string_view version = line.substr(second + 1);
    if (!std::all_of(method.begin(), method.end(), IsTokenChar)) {
      Refuse(c, 400, "malformed request method");
      return -1;
    }
    if (version != "HTTP/1.1" && version != "HTTP/1.0") {
      if (version.substr(0, 5) == "HTTP/") {
        Refuse(c, 505, "only HTTP/1.0 and HTTP/1.1 are served");
      } else {
        Refuse(c, 400, "malformed request line (no HTTP version)");
      }
      return -1;
    }
    if (target.empty() || target.front() != '/') {
      Refuse(c, 400, "request target must be an absolute path (origin form)");
      return -1;
    }
    httplib::Request request;
    request.method = std::string(method);
    request.version = std::string(version);
    request.target = std::string(target);
    const size_t question = target.find('?');
    request.path = Decode(target.substr(0, question), false);
    if (question != std::string_view::npos) ParseQuery(target.substr(question + 1), request.params);
    request.remote_addr = c.remote_ip;
    request.remote_port = c.remote_port;

    size_t lines = 0;
    size_t position = line_end + 2;
    while (position < end + 2) {
      size_t next = c.in.find("\r\n", position);
      if (next == std::string::npos || next > end) next = end;
      const std::string_view header(c.in.data() + position, next - position);
      position = next + 2;
      if (++lines > kMaxHeaderLines) {
        Refuse(c, 431, "more than " + std::to_string(kMaxHeaderLines) + " header lines");
        return -1;
      }
      const size_t colon = header.find(':');
      if (colon == std::string_view::npos || colon == 0 ||
          !std::all_of(header.begin(), header.begin() + static_cast<long>(colon), IsTokenChar)) {
        Refuse(c, 400, "malformed header line");
        return -1;
      }
      request.headers.emplace(std::string(header.substr(0, colon)),
                              Trim(std::string(header.substr(colon + 1))));
    }

    size_t length = 0;
    if (request.has_header("Transfer-Encoding")) {
      Refuse(c, 411, "request bodies must be sent with Content-Length (no Transfer-Encoding)");
      return -1;
    }
    const size_t lengths = request.get_header_value_count("Content-Length");
    for (size_t i = 0; i < lengths; ++i) {
      const std::string value = request.get_header_value("Content-Length", i);
      if (value.empty() || value.size() > 18 ||
          !std::all_of(value.begin(), value.end(), [](char d) { return d >= '0' && d <= '9'; })) {
        Refuse(c, 400, "malformed Content-Length '" + value + "'");
        return -1;
      }
      const size_t parsed = std::stoull(value);
      if (i > 0 && parsed != length) {
        Refuse(c, 400, "conflicting Content-Length headers");
        return -1;
      }
      length = parsed;
    }
    if (length > options.max_body_bytes) {
      Refuse(c, 413, "request body of " + std::to_string(length) + " bytes is over the limit of " +
                         std::to_string(options.max_body_bytes));
      return -1;
    }
    const std::string connection = request.get_header_value("Connection");
    c.keep_alive = version == "HTTP/1.1" ? !HasToken(connection, "close")
                                         : HasToken(connection, "keep-alive");
    c.head_method = request.method == "HEAD";
    if (c.head_method) request.method = "GET";
    const std::string expect = request.get_header_value("Expect");
    if (!expect.empty()) {
      if (ToLower(Trim(expect)) != "100-continue") {
        Refuse(c, 417, "unsupported Expect: " + expect);
        return -1;
      }
      if (c.in.size() < end + 4 + length) {
        c.out += "HTTP/1.1 100 Continue\r\n\r\n";
      }
    }
    c.request = std::move(request);
    c.have_head = true;
    c.head_bytes = end + 4;
    c.body_bytes = length;
  }
  if (c.in.size() < c.head_bytes + c.body_bytes) return 0;
  c.request.body.assign(c.in, c.head_bytes, c.body_bytes);
  c.in.erase(0, c.head_bytes + c.body_bytes);
  c.have_head = false;
  c.request_started = false;
  c.scanned = 0;
  return 1;
}

void EventServer::Impl::Dispatch(Connection& c, Clock::time_point now) {
  auto request = std::make_shared<httplib::Request>(std::move(c.request));
  c.request = httplib::Request();
  const bool keep_alive = c.keep_alive && !c.peer_closed;
  const bool head_method = c.head_method;
  bool slow = true;
  try {
    slow = is_slow(*request);
  } catch (...) {
  }
  const auto run = [this, request, now](httplib::Response& response) {
    try {
      handler(*request, response, now);
    } catch (const std::exception& error) {
      spdlog::error("{} {}: {}", request->method, request->path, error.what());
      response = httplib::Response();
      write_error(500, std::string("internal error: ") + error.what(), response);
      response.status = 500;
    } catch (...) {
      response = httplib::Response();
      write_error(500, "internal error", response);
      response.status = 500;
    }
    if (response.status < 100) response.status = 200;
  };
  if (!slow) {
    httplib::Response response;
    run(response);
    Queue(c, std::move(response), keep_alive, head_method);
    return;
  }
  c.state = State::kWaiting;
  SetEvents(c, 0);
  Connection* connection = &c;
  Loop* loop = c.loop;
  const bool submitted = pool.Submit([this, connection, loop, run, keep_alive, head_method] {
    auto response = std::make_unique<httplib::Response>();
    run(*response);
    {
      std::lock_guard<std::mutex> lock(loop->mutex);
      loop->completions.push_back({connection, std::move(response), keep_alive, head_method});
    }
    const uint64_t one = 1;
    [[maybe_unused]] const ssize_t wrote = ::write(loop->wake, &one, sizeof(one));
  });
  if (!submitted) Close(c);
}

void EventServer::Impl::Queue(Connection& c, httplib::Response response, bool keep_alive,
                              bool head_method) {
  if (HasToken(response.get_header_value("Connection"), "close")) keep_alive = false;
  const bool streamed = static_cast<bool>(response.content_provider_);
  c.out += ResponseHead(response, streamed ? response.content_length_ : response.body.size(),
                        keep_alive);
  if (!head_method) {
    if (streamed) {
      c.streaming = std::make_unique<httplib::Response>(std::move(response));
      c.stream_offset = 0;
    } else {
      c.out += response.body;
    }
  }
  c.close_after = !keep_alive;
  c.state = State::kWriting;
}

bool EventServer::Impl::Flush(Connection& c, Clock::time_point now) {
  for (;;) {
    while (c.out_sent < c.out.size()) {
      const ssize_t sent =
          ::send(c.fd, c.out.data() + c.out_sent, c.out.size() - c.out_sent, MSG_NOSIGNAL);
      if (sent > 0) {
        c.out_sent += static_cast<size_t>(sent);
        c.last_progress = now;
        continue;
      }
      if (sent < 0 && errno == EINTR) continue;
      if (sent < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        SetEvents(c, EPOLLOUT);
        return false;
      }
      Close(c);
      return false;
    }
    c.out.clear();
    c.out_sent = 0;
    if (c.streaming) {
      httplib::Response& response = *c.streaming;
      const size_t length = response.content_length_;
      if (c.stream_offset < length) {
        const size_t step = std::min(kStreamChunk, length - c.stream_offset);
        httplib::DataSink sink;
        size_t produced = 0;
        sink.write = [&](const char* data, size_t size) {
          const size_t take = std::min(size, length - c.stream_offset - produced);
          c.out.append(data, take);
          produced += take;
          return true;
        };
        sink.is_writable = [] { return true; };
        sink.done = [] {};
        bool ok = false;
        try {
          ok = response.content_provider_(c.stream_offset, step, sink);
        } catch (...) {
          ok = false;
        }
        if (!ok || produced == 0) {
          // The length is promised already: all that is left is to cut the
          // connection.
          spdlog::warn("serve: a streamed response ended early at byte {} of {}", c.stream_offset,
                       length);
          Close(c);
          return false;
        }
        c.stream_offset += produced;
        continue;
      }
      response.content_provider_success_ = true;
      c.streaming.reset();
    }
    if (c.state == State::kWriting) {
      if (c.close_after) {
        ::shutdown(c.fd, SHUT_WR);
        c.state = State::kLingering;
        c.linger_began = now;
        c.in.clear();
        SetEvents(c, EPOLLIN | EPOLLRDHUP);
        return false;
      }
      c.state = State::kReading;
    }
    return c.state == State::kReading;
  }
}

void EventServer::Impl::Drive(Connection& c, Clock::time_point now) {
  while (!c.closed) {
    if (!Flush(c, now) || c.closed) return;
    if (c.state != State::kReading) return;
    const int parsed = Parse(c, now);
    if (parsed < 0) continue;  // the refusal is queued; Flush sends it
    if (parsed == 0) {
      if (!c.out.empty()) continue;  // "100 Continue"
      if (c.peer_closed) {
        Close(c);
      } else {
        SetEvents(c, EPOLLIN | EPOLLRDHUP);
      }
      return;
    }
    Dispatch(c, now);
  }
}

void EventServer::Impl::OnEvent(Connection& c, uint32_t events, Clock::time_point now) {
  if (c.closed) return;
  if (c.state == State::kWaiting) {
    // Only errors and hang-ups arrive while the pool has the request: stop
    // listening (level-triggered, they would repeat) and close when the
    // answer comes back.
    if ((events & (EPOLLERR | EPOLLHUP)) != 0) {
      epoll_ctl(c.loop->epoll, EPOLL_CTL_DEL, c.fd, nullptr);
      c.registered = false;
      c.abandoned = true;
    }
    return;
  }
  if ((events & EPOLLERR) != 0) {
    Close(c);
    return;
  }
  if ((events & (EPOLLIN | EPOLLRDHUP | EPOLLHUP)) != 0) {
    char buffer[kReadChunk];
    for (;;) {
      const ssize_t got = ::recv(c.fd, buffer, sizeof(buffer), 0);
      if (got > 0) {
        if (c.state == State::kLingering) {
          c.lingered += static_cast<size_t>(got);
          if (c.lingered > kLingerBytes) break;
          continue;
        }
        c.in.append(buffer, static_cast<size_t>(got));
        // Enough for any acceptable request: parse before reading more.
        if (c.in.size() > options.max_header_bytes + options.max_body_bytes) break;
        continue;
      }
      if (got == 0) {
        c.peer_closed = true;
        break;
      }
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) break;
      Close(c);
      return;
    }
    if (c.state == State::kLingering) {
      if (c.peer_closed || c.lingered > kLingerBytes) Close(c);
      return;
    }
    if ((events & EPOLLHUP) != 0 && !c.peer_closed) c.peer_closed = true;
  }
  Drive(c, now);
}

void EventServer::Impl::Adopt(Loop& loop, int fd, const sockaddr_storage& address) {
  auto connection = std::make_unique<Connection>();
  Connection& c = *connection;
  c.fd = fd;
  c.loop = &loop;
  c.last_progress = Clock::now();
  char ip[INET6_ADDRSTRLEN] = {0};
  if (address.ss_family == AF_INET) {
    const auto* v4 = reinterpret_cast<const sockaddr_in*>(&address);
    inet_ntop(AF_INET, &v4->sin_addr, ip, sizeof(ip));
    c.remote_port = ntohs(v4->sin_port);
  } else if (address.ss_family == AF_INET6) {
    const auto* v6 = reinterpret_cast<const sockaddr_in6*>(&address);
    inet_ntop(AF_INET6, &v6->sin6_addr, ip, sizeof(ip));
    c.remote_port = ntohs(v6->sin6_port);
  }
  c.remote_ip = ip;
  epoll_event event{};
  event.events = EPOLLIN | EPOLLRDHUP;
  event.data.ptr = &c;
  if (epoll_ctl(loop.epoll, EPOLL_CTL_ADD, fd, &event) != 0) {
    ::close(fd);
    loop.count.fetch_sub(1);
    open.fetch_sub(1);
    return;
  }
  c.events = event.events;
  loop.connections.emplace(&c, std::move(connection));
}

void EventServer::Impl::Accept(Loop& loop) {
  for (int accepted = 0; accepted < 256; ++accepted) {
    sockaddr_storage address{};
    socklen_t size = sizeof(address);
    const int fd = ::accept4(listen_fd, reinterpret_cast<sockaddr*>(&address), &size,
                             SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {
      if (errno == EINTR || errno == ECONNABORTED || errno == EPROTO) continue;
      if (errno == EMFILE || errno == ENFILE || errno == ENOBUFS || errno == ENOMEM) {
        // Out of descriptors: pause accepting until the next sweep, instead
        // of spinning on a listening socket that stays readable.
        if (!warned_fd_limit.exchange(true)) {
          spdlog::warn("serve: cannot accept connections: {} (raise ulimit -n)",
                       std::strerror(errno));
        }
        epoll_ctl(loop.epoll, EPOLL_CTL_DEL, listen_fd, nullptr);
        loop.listening = false;
      }
      return;
    }
    if (open.load() >= static_cast<size_t>(options.max_connections)) {
      httplib::Response response;
      write_error(503, "too many open connections (" + std::to_string(options.max_connections) +
                           "); try again later", response);
      response.status = 503;
      response.set_header("Retry-After", "1");
      const std::string answer =
          ResponseHead(response, response.body.size(), /*keep_alive=*/false) + response.body;
      [[maybe_unused]] const ssize_t sent = ::send(fd, answer.data(), answer.size(), MSG_NOSIGNAL);
      ::close(fd);
      continue;
    }
    const int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    open.fetch_add(1);
    // The loop with the fewest connections takes it.
    Loop* target = &loop;
    for (const auto& other : loops) {
      if (other->count.load() < target->count.load()) target = other.get();
    }
    target->count.fetch_add(1);
    if (target == &loop) {
      Adopt(loop, fd, address);
    } else {
      {
        std::lock_guard<std::mutex> lock(target->mutex);
        target->incoming.emplace_back(fd, address);
      }
      const uint64_t wake = 1;
      [[maybe_unused]] const ssize_t wrote = ::write(target->wake, &wake, sizeof(wake));
    }
  }
}

void EventServer::Impl::TakeMail(Loop& loop, Clock::time_point now) {
  uint64_t value = 0;
  [[maybe_unused]] const ssize_t got = ::read(loop.wake, &value, sizeof(value));
  std::vector<Completion> completions;
  std::vector<std::pair<int, sockaddr_storage>> incoming;
  {
    std::lock_guard<std::mutex> lock(loop.mutex);
    completions.swap(loop.completions);
    incoming.swap(loop.incoming);
  }
  for (auto& [fd, address] : incoming) Adopt(loop, fd, address);
  for (Completion& done : completions) {
    Connection& c = *done.connection;
    if (c.closed) continue;
    if (c.abandoned) {
      Close(c);
      continue;
    }
    c.state = State::kReading;
    Queue(c, std::move(*done.response), done.keep_alive, done.head_method);
    Drive(c, now);
  }
}

void EventServer::Impl::Sweep(Loop& loop, Clock::time_point now) {
  loop.last_sweep = now;
  if (!loop.listening && loop.index == 0) {
    epoll_event event{};
    event.events = EPOLLIN;
    event.data.ptr = nullptr;
    if (epoll_ctl(loop.epoll, EPOLL_CTL_ADD, listen_fd, &event) == 0) loop.listening = true;
  }
  const auto older = [&](Clock::time_point since, int seconds) {
    return now - since > std::chrono::seconds(seconds);
  };
  std::vector<Connection*> timed_out;
  for (auto& [key, connection] : loop.connections) {
    Connection& c = *connection;
    if (c.closed) continue;
    switch (c.state) {
      case State::kReading:
        if (c.request_started && older(c.request_began, options.read_timeout_s)) {
          timed_out.push_back(&c);
        } else if (!c.request_started && older(c.last_progress, options.keep_alive_timeout_s)) {
          Close(c);
        }
        break;
      case State::kWriting:
        if (older(c.last_progress, options.write_timeout_s)) Close(c);
        break;
      case State::kLingering:
        if (now - c.linger_began > kLingerTime) Close(c);
        break;
      case State::kWaiting:
        break;
    }
  }
  for (Connection* c : timed_out) {
    Refuse(*c, 408, "request not received within " + std::to_string(options.read_timeout_s) +
                        " s");
    Drive(*c, now);
  }
}

namespace {
thread_local bool on_loop_thread = false;
}  // namespace

bool EventServer::OnLoopThread() { return on_loop_thread; }

void EventServer::Impl::RunLoop(Loop& loop) {
  on_loop_thread = true;
  std::vector<epoll_event> events(256);
  while (!stopping.load()) {
    const int ready = epoll_wait(loop.epoll, events.data(), static_cast<int>(events.size()), 500);
    if (stopping.load()) break;
    const Clock::time_point now = Clock::now();
    for (int i = 0; i < std::max(ready, 0); ++i) {
      void* key = events[i].data.ptr;
      if (key == nullptr) {
        Accept(loop);
      } else if (key == &loop) {
        TakeMail(loop, now);
      } else {
        OnEvent(*static_cast<Connection*>(key), events[i].events, now);
      }
    }
    if (now - loop.last_sweep > std::chrono::milliseconds(500)) Sweep(loop, now);
    Reap(loop);
  }
}

EventServer::EventServer(EventServerOptions options, Handler handler, SlowPredicate is_slow,
                         ErrorWriter write_error)
    : impl_(std::make_unique<Impl>()) {
  options.Check();
  if (!handler || !is_slow || !write_error) ThrowInputError("EventServer", "missing a callback");
  impl_->options = options;
  impl_->handler = std::move(handler);
  impl_->is_slow = std::move(is_slow);
  impl_->write_error = std::move(write_error);
}

EventServer::~EventServer() {
  Stop();
  std::unique_lock<std::mutex> lock(impl_->serve_mutex);
  impl_->serve_wake.wait(lock, [this] { return !impl_->running.load(); });
  lock.unlock();
  if (impl_->listen_fd >= 0) ::close(impl_->listen_fd);
}

int EventServer::Bind(const std::string& host, int port) {
  if (impl_->listen_fd >= 0) ThrowInputError("EventServer", "already bound");
  std::string name = Trim(host);
  if (name.size() >= 2 && name.front() == '[' && name.back() == ']') {
    name = name.substr(1, name.size() - 2);
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  const int status = getaddrinfo(name.c_str(), service.c_str(), &hints, &found);
  if (status != 0) ThrowInputError("--host", "cannot resolve '" + host + "': " + gai_strerror(status));
  std::string failure = "no address";
  // IPv4 first: "localhost" may resolve to ::1 first, and clients asking
  // for 127.0.0.1 would not reach a socket bound there.
  std::vector<addrinfo*> candidates;
  for (addrinfo* address = found; address != nullptr; address = address->ai_next) {
    candidates.push_back(address);
  }
  std::stable_partition(candidates.begin(), candidates.end(),
                        [](const addrinfo* address) { return address->ai_family == AF_INET; });
  for (addrinfo* address : candidates) {
    const int fd = ::socket(address->ai_family,
                            address->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC,
                            address->ai_protocol);
    if (fd < 0) continue;
    const int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
    if (::bind(fd, address->ai_addr, address->ai_addrlen) != 0 ||
        ::listen(fd, impl_->options.listen_backlog) != 0) {
      failure = std::strerror(errno);
      ::close(fd);
      continue;
    }
    sockaddr_storage bound{};
    socklen_t size = sizeof(bound);
    getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &size);
    const int bound_port = bound.ss_family == AF_INET6
                               ? ntohs(reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port)
                               : ntohs(reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
    freeaddrinfo(found);
    impl_->listen_fd = fd;
    return bound_port;
  }
  freeaddrinfo(found);
  ThrowInputError(port == 0 ? "--host" : "--port",
                  "cannot bind " + host + ":" + service + " (" + failure + ")");
}

void EventServer::Serve() {
  Impl& impl = *impl_;
  if (impl.listen_fd < 0) ThrowInputError("EventServer", "Serve() before Bind()");
  {
    std::lock_guard<std::mutex> lock(impl.serve_mutex);
    if (impl.stopping.load() || impl.running.load()) return;
    impl.running = true;
  }
  // Every connection is a descriptor: allow as many as the hard limit lets.
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) == 0) {
    const rlim_t wanted = static_cast<rlim_t>(impl.options.max_connections) + 256;
    if (limit.rlim_cur < wanted && limit.rlim_cur < limit.rlim_max) {
      limit.rlim_cur = std::min(wanted, limit.rlim_max);
      setrlimit(RLIMIT_NOFILE, &limit);
    }
  }
  for (int i = 0; i < impl.options.io_threads; ++i) {
    auto loop = std::make_unique<Impl::Loop>();
    loop->index = static_cast<size_t>(i);
    loop->epoll = epoll_create1(EPOLL_CLOEXEC);
    loop->wake = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (loop->epoll < 0 || loop->wake < 0) {
      throw std::runtime_error(std::string("serve: cannot create an event loop: ") +
                               std::strerror(errno));
    }
    epoll_event event{};
    event.events = EPOLLIN;
    event.data.ptr = loop.get();
    epoll_ctl(loop->epoll, EPOLL_CTL_ADD, loop->wake, &event);
    if (i == 0) {
      event.data.ptr = nullptr;
      epoll_ctl(loop->epoll, EPOLL_CTL_ADD, impl.listen_fd, &event);
      loop->listening = true;
    }
    impl.loops.push_back(std::move(loop));
  }
  impl.pool.Start(impl.options.worker_threads);
  for (auto& loop : impl.loops) {
    Impl::Loop* raw = loop.get();
    loop->thread = std::thread([&impl, raw] { impl.RunLoop(*raw); });
  }
  {
    std::unique_lock<std::mutex> lock(impl.serve_mutex);
    impl.serve_wake.wait(lock, [&impl] { return impl.stopping.load(); });
  }
  for (auto& loop : impl.loops) {
    const uint64_t one = 1;
    [[maybe_unused]] const ssize_t wrote = ::write(loop->wake, &one, sizeof(one));
  }
  for (auto& loop : impl.loops) loop->thread.join();
  // In-flight slow requests finish; their answers go nowhere.
  impl.pool.Stop();
  for (auto& loop : impl.loops) {
    for (auto& [key, connection] : loop->connections) ::close(connection->fd);
    loop->connections.clear();
    for (auto& [fd, address] : loop->incoming) ::close(fd);
    loop->incoming.clear();
    loop->completions.clear();
    ::close(loop->wake);
    ::close(loop->epoll);
  }
  impl.loops.clear();
  impl.open = 0;
  {
    std::lock_guard<std::mutex> lock(impl.serve_mutex);
    impl.running = false;
  }
  impl.serve_wake.notify_all();
}

void EventServer::Stop() {
  {
    std::lock_guard<std::mutex> lock(impl_->serve_mutex);
    impl_->stopping = true;
  }
  impl_->serve_wake.notify_all();
}

bool EventServer::running() const { return impl_->running.load() && !impl_->stopping.load(); }
int EventServer::listen_socket() const { return impl_->listen_fd; }
size_t EventServer::open_connections() const { return impl_->open.load(); }

}  // namespace mcoo::query
