#pragma once

// An event-driven HTTP/1.1 front end: a few epoll loops read, parse and
// answer requests on any number of keep-alive connections, and a worker
// pool runs the requests that may compute for long.
//
// cpp-httplib's server holds one thread per open connection for as long as
// it stays open: 64 keep-alive clients need 64 threads, which on a 2-core
// machine contend for the cores with a long scheduling tail (and a client
// beyond the pool waits until another disconnects). Here a connection costs
// a buffer, not a thread: each loop serves its connections in the order
// their bytes arrive, and a request that can take long (an export, a
// relational query, a version still to be loaded) is handed to the pool so
// that it holds up no other connection. Requests and responses are
// cpp-httplib's types, so that handlers are written once against its API
// (and its client talks to this server in the tests).
//
//   EventServer server(options, handler, is_slow, write_error);
//   int port = server.Bind("127.0.0.1", 0);   // throws InputError
//   server.Serve();                           // blocks until Stop()
//
// What the front end itself enforces (each with a JSON error from
// `write_error` and, where the stream cannot go on, a lingering close):
// request line <= max_uri_bytes (414), head <= max_header_bytes (431),
// Content-Length <= max_body_bytes (413), bodies sent with a length (411
// for Transfer-Encoding), HTTP/1.0 and 1.1 only (505), a started request
// complete within read_timeout_s (408), idle keep-alive connections closed
// after keep_alive_timeout_s, a response that makes no progress for
// write_timeout_s abandoned, and at most max_connections open (503).
// "Expect: 100-continue" is answered; HEAD is answered as GET without the
// body; pipelined requests are answered in order.

#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>

namespace httplib {
struct Request;
struct Response;
}  // namespace httplib

namespace mcoo::query {

struct EventServerOptions {
  // Event loops (>= 1): at most this many fast requests are answered at once.
  int io_threads = 2;
  // Threads for slow requests (>= 1).
  int worker_threads = 8;
  // Longest request line, and whole request head, in bytes.
  size_t max_uri_bytes = 8192;
  size_t max_header_bytes = 64 * 1024;
  // Largest request body in bytes (>= 1).
  size_t max_body_bytes = 1 << 20;
  // Seconds (>= 1): a started request must arrive completely within
  // read_timeout_s; a connection with no request closes after
  // keep_alive_timeout_s; a response that cannot be written for
  // write_timeout_s is abandoned.
  int read_timeout_s = 5;
  int write_timeout_s = 5;
  int keep_alive_timeout_s = 5;
  // Open connections at most (>= 1); more are answered 503 and closed.
  int max_connections = 4096;
  // Pending-connection queue of the listening socket (>= 1).
  int listen_backlog = 1024;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

class EventServer {
 public:
  using Clock = std::chrono::steady_clock;
  // Answers one complete request (HEAD arrives as GET). `arrival` is when
  // its last byte was read. Runs on a loop thread, or on a worker thread
  // when `is_slow` said so; must not throw (an escaping exception is
  // answered 500).
  using Handler =
      std::function<void(const httplib::Request&, httplib::Response&, Clock::time_point arrival)>;
  // Whether a request goes to the worker pool. Runs on the loop thread; must
  // be quick and must not throw (an exception counts as "slow").
  using SlowPredicate = std::function<bool(const httplib::Request&)>;
  // Fills the answer to a request the front end refuses itself.
  using ErrorWriter = std::function<void(int status, const std::string& message, httplib::Response&)>;

  EventServer(EventServerOptions options, Handler handler, SlowPredicate is_slow,
              ErrorWriter write_error);
  // Stops and joins every thread.
  ~EventServer();
  EventServer(const EventServer&) = delete;
  EventServer& operator=(const EventServer&) = delete;

  // Binds and listens on host:port (0: any free port); returns the port.
  // Throws InputError when the address cannot be resolved or bound.
  int Bind(const std::string& host, int port);
  // Runs the loops and the pool until Stop(). Binding must come first.
  void Serve();
  // Makes Serve() return: in-flight slow requests finish, their answers and
  // all open connections are dropped. Any thread, repeatedly; a Stop()
  // before Serve() makes it return at once.
  void Stop();
  // True while Serve() accepts connections.
  bool running() const;
  // The listening socket (-1 before Bind()).
  int listen_socket() const;
  // Connections open now, over all loops.
  size_t open_connections() const;
  // True on an event-loop thread, where requests is_slow() passed run
  // (false on the worker pool and on any other thread).
  static bool OnLoopThread();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mcoo::query
