#pragma once

// The HTTP query server behind `mcoo serve`: the /api/v1 endpoints of
// docs/http_api.md over a MapService, plus the web viewer's static files.
//
//   HttpServerOptions options;            // 127.0.0.1:8080, no token
//   HttpServer server(MapService::Open("maps/demo"), options);
//   server.Bind();                        // throws InputError on a bad host/port
//   server.Serve();                       // blocks until Stop()
//
// Safe by default: binds loopback; refuses a non-loopback host without a
// bearer token; bounds bodies, k, page sizes, timeouts and threads; every
// failure is answered as {"error": {"code", "message", "status"}} with a
// 4xx/5xx status; static files never leave the web root. Requests are
// read and answered by an event-driven front end (query/event_server.h) on
// cpp-httplib's request and response types, which stay behind the pimpl so
// that including this header does not pull them in.

#include <cstddef>
#include <functional>
#include <memory>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "query/map_service.h"

namespace mcoo::query {

struct HttpServerOptions {
  // Address to bind. Loopback (127.0.0.0/8, ::1, localhost) unless a token
  // is set.
  std::string host = "127.0.0.1";
  // TCP port; 0 binds a free port (see HttpServer::port()).
  int port = 8080;
  // Bearer token required on every /api request when non-empty.
  std::string token;
  // Folder of static files served at / ("" serves none).
  std::string web_root;
  // Largest request body in bytes (>= 1); larger requests get 413.
  size_t max_body_bytes = 1 << 20;
  // Event-loop threads (0: one per hardware thread) that read requests,
  // answer the quick ones (text searches, listings, lookups, static files)
  // and write every answer; connections cost no thread.
  int io_threads = 0;
  // Worker threads (1..256) for the requests that may compute long:
  // embedding searches, relational queries, exports and versions still to
  // be loaded.
  int threads = 8;
  // Open connections at most (1..1e6); more are answered 503.
  int max_connections = 4096;
  // Socket read and write timeouts in seconds (>= 1).
  int read_timeout_s = 5;
  int write_timeout_s = 5;
  // Keep-alive: idle seconds before a connection closes (>= 1).
  int keep_alive_timeout_s = 5;
  // Compute time one query may take, in milliseconds (>= 1), counted from
  // the request's arrival: a search, relation or listing still scanning
  // after it is answered 503 "deadline_exceeded", so that no request holds
  // a worker thread for long.
  int request_deadline_ms = 2000;
  // Pending-connection queue of the listening socket (1..65535; the kernel
  // caps it at net.core.somaxconn). A burst of new connections beyond it has
  // SYNs dropped, and each drop costs the client a 1-3 s retransmission.
  int listen_backlog = 1024;
  // Embedding searches and relational queries (the requests that scan)
  // computing at once (0: one per hardware thread); the rest wait in
  // arrival order until their deadline (see query/admission.h). Text
  // searches, listings and lookups read O(k) rows and are not gated.
  int max_running_queries = 0;
  // One access-log line (spdlog, info) per request.
  bool access_log = true;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

// True for 127.0.0.0/8, ::1 and "localhost".
bool IsLoopbackHost(const std::string& host);

// The OpenAPI 3 document served at /api/v1/openapi.json.
nlohmann::json OpenApiDocument();

class HttpServer {
 public:
  HttpServer(std::unique_ptr<MapService> service, HttpServerOptions options);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Binds the listening socket; returns the port. Throws InputError when the
  // options are invalid, a non-loopback host has no token, or the address
  // cannot be bound.
  int Bind();
  // Accepts requests until Stop(); binds first when Bind() was not called.
  void Serve();
  // Bind() and Serve() on a background thread (tests, embedding); returns
  // the port once the server accepts connections.
  int Start();
  // Stops accepting and returns from Serve() (joins Start()'s thread when
  // called from another thread). Safe to call from any thread, repeatedly.
  void Stop();

  // The bound port (0 before Bind()).
  int port() const;
  const HttpServerOptions& options() const;
  MapService& service();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mcoo::query
