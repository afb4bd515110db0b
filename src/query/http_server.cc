#include "query/http_server.h"

#include <arpa/inet.h>
#include <sys/socket.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <random>
#include <set>
#include <system_error>
#include <thread>
#include <unordered_map>
#include <utility>

#include <httplib.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "graph/export/map_export.h"
#include "graph/util/error.h"
#include "graph/util/parallel.h"
#include "graph/util/string_util.h"
#include "query/admission.h"
#include "query/event_server.h"
#include "query/json_body.h"
#include "query/query_api.h"

namespace mcoo::query {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

// Debian's cpp-httplib 0.11 brotli-compresses, at its slowest setting, every
// response whose type is exactly "application/json" or "application/javascript"
// or starts with "text/" when the client accepts br (browsers do): seconds
// for a large script or listing. Types with a charset parameter are not in
// its list, so JSON and scripts go out uncompressed (and fast).
constexpr const char* kJsonType = "application/json; charset=utf-8";

// Arrival of the request this thread handles: set by Handle, read by the
// handlers (took_ms, deadlines) and the access log.
thread_local Clock::time_point request_start;

double MillisecondsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

std::string ErrorCode(int status) {
  switch (status) {
    case 400:
      return "bad_request";
    case 401:
      return "unauthorized";
    case 403:
      return "forbidden";
    case 404:
      return "not_found";
    case 405:
      return "method_not_allowed";
    case 408:
      return "request_timeout";
    case 411:
      return "length_required";
    case 413:
      return "payload_too_large";
    case 414:
      return "uri_too_long";
    case 416:
      return "range_not_satisfiable";
    case 417:
      return "expectation_failed";
    case 431:
      return "header_too_large";
    case 500:
      return "internal";
    case 501:
      return "not_implemented";
    case 503:
      return "unavailable";
    case 505:
      return "http_version_not_supported";
    default:
      return status >= 500 ? "internal" : "error";
  }
}

void SetError(httplib::Response& res, int status, const std::string& message,
              const std::string& code = "") {
  res.status = status;
  const json body = {{"error",
                      {{"code", code.empty() ? ErrorCode(status) : code},
                       {"message", message},
                       {"status", status}}}};
  res.set_content(body.dump(), kJsonType);
}

void SetJson(httplib::Response& res, const json& body) {
  res.status = 200;
  res.set_content(body.dump(), kJsonType);
}

// Constant-time comparison, so that response timing does not reveal how
// much of a guessed token was right.
bool SameSecret(const std::string& a, const std::string& b) {
  unsigned char difference = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < a.size(); ++i) {
    difference |= static_cast<unsigned char>(a[i] ^ (i < b.size() ? b[i] : 0));
  }
  return difference == 0;
}

json ParseBody(const httplib::Request& req) {
  if (Trim(req.body).empty()) ThrowInputError("body", "empty; expected a JSON object");
  try {
    return ParseJsonBody(req.body);
  } catch (const json::parse_error& error) {
    ThrowInputError("body", std::string("malformed JSON: ") + error.what());
  }
}

std::string ContentTypeOf(const fs::path& path) {
  const std::string extension = ToLower(path.extension().string());
  static const std::vector<std::pair<std::string, std::string>> kTypes = {
      {".html", "text/html; charset=utf-8"},
      {".htm", "text/html; charset=utf-8"},
      {".js", "application/javascript; charset=utf-8"},
      {".mjs", "application/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", kJsonType},
      {".map", kJsonType},
      {".svg", "image/svg+xml"},
      {".png", "image/png"},
      {".jpg", "image/jpeg"},
      {".jpeg", "image/jpeg"},
      {".gif", "image/gif"},
      {".ico", "image/x-icon"},
      {".wasm", "application/wasm"},
      {".glb", "model/gltf-binary"},
      {".txt", "text/plain; charset=utf-8"},
      {".woff2", "font/woff2"},
  };
  for (const auto& [known, type] : kTypes) {
    if (extension == known) return type;
  }
  return "application/octet-stream";
}

std::string ExportContentType(ExportFormat format) {
  switch (format) {
    case ExportFormat::kJson:
      return kJsonType;
    case ExportFormat::kGlb:
      return "model/gltf-binary";
    case ExportFormat::kTum:
    case ExportFormat::kKitti:
      return "text/plain; charset=utf-8";
    default:
      return "application/octet-stream";
  }
}

std::string ExportExtension(ExportFormat format) {
  switch (format) {
    case ExportFormat::kJson:
      return "json";
    case ExportFormat::kGlb:
      return "glb";
    case ExportFormat::kPly:
      return "ply";
    case ExportFormat::kTum:
      return "tum";
    case ExportFormat::kKitti:
      return "kitti.txt";
    default:
      return "bin";
  }
}

}  // namespace

void HttpServerOptions::Check() const {
  const auto require = [](bool ok, const char* field, const std::string& rule) {
    if (!ok) ThrowInputError(std::string("HttpServerOptions.") + field, rule);
  };
  require(!Trim(host).empty(), "host", "must not be empty");
  require(port >= 0 && port <= 65535, "port", "must be in [0, 65535]");
  require(max_body_bytes >= 1, "max_body_bytes", "must be >= 1");
  require(threads >= 1 && threads <= 256, "threads", "must be in [1, 256]");
  require(io_threads >= 0 && io_threads <= 256, "io_threads",
          "must be in [0, 256] (0: one per hardware thread)");
  require(max_connections >= 1 && max_connections <= 1000000, "max_connections",
          "must be in [1, 1000000]");
  require(read_timeout_s >= 1, "read_timeout_s", "must be >= 1");
  require(write_timeout_s >= 1, "write_timeout_s", "must be >= 1");
  require(keep_alive_timeout_s >= 1, "keep_alive_timeout_s", "must be >= 1");
  require(request_deadline_ms >= 1, "request_deadline_ms", "must be >= 1");
  require(max_running_queries >= 0 && max_running_queries <= 256, "max_running_queries",
          "must be in [0, 256] (0: one per hardware thread)");
  require(listen_backlog >= 1 && listen_backlog <= 65535, "listen_backlog",
          "must be in [1, 65535]");
  require(token.find_first_of("\r\n") == std::string::npos, "token",
          "must not contain line breaks");
}

bool IsLoopbackHost(const std::string& host) {
  std::string name = ToLower(Trim(host));
  if (name.size() >= 2 && name.front() == '[' && name.back() == ']') {
    name = name.substr(1, name.size() - 2);
  }
  if (name == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, name.c_str(), &v4) == 1) {
    return (ntohl(v4.s_addr) >> 24) == 127;
  }
  in6_addr v6{};
  if (inet_pton(AF_INET6, name.c_str(), &v6) == 1) {
    static const in6_addr kLoopback = IN6ADDR_LOOPBACK_INIT;
    if (std::equal(std::begin(v6.s6_addr), std::end(v6.s6_addr), std::begin(kLoopback.s6_addr))) {
      return true;
    }
    // ::ffff:127.x.y.z
    const bool mapped =
        std::all_of(v6.s6_addr, v6.s6_addr + 10, [](uint8_t b) { return b == 0; }) &&
        v6.s6_addr[10] == 0xff && v6.s6_addr[11] == 0xff;
    return mapped && v6.s6_addr[12] == 127;
  }
  return false;
}

struct HttpServer::Impl {
  using Route = std::function<void(const httplib::Request&, httplib::Response&)>;

  std::unique_ptr<MapService> service;
  HttpServerOptions options;
  std::unique_ptr<EventServer> server;
  // Canonical web root ("" when none).
  fs::path web_root;
  std::atomic<int> port{0};
  std::unique_ptr<AdmissionGate> gate;
  // Routes by exact path; /api/v1/nodes/{id} is matched by prefix.
  std::unordered_map<std::string, Route> get_routes;
  std::unordered_map<std::string, Route> post_routes;
  Route node_route;
  bool bound = false;
  std::thread thread;
  Clock::time_point started = Clock::now();

  void Install();
  // Answers one request (EventServer's handler): authorization, routing,
  // errors as JSON, the access log.
  void Handle(const httplib::Request& req, httplib::Response& res, Clock::time_point arrival);
  void Respond(const httplib::Request& req, httplib::Response& res);
  // Whether a request may compute long (and so runs on a worker thread).
  bool IsSlow(const httplib::Request& req) const;
  void ServeStatic(const httplib::Request& req, httplib::Response& res) const;
  void ServeExport(const httplib::Request& req, httplib::Response& res) const;
  std::shared_ptr<const QueryEngine> EngineFor(const httplib::Request& req, const json* body) const;
  // This request's compute deadline, counted from its arrival.
  Deadline RequestDeadline() const {
    return Deadline::After(std::chrono::milliseconds(options.request_deadline_ms), request_start);
  }
};

std::shared_ptr<const QueryEngine> HttpServer::Impl::EngineFor(const httplib::Request& req,
                                                               const json* body) const {
  const MapVersion from_params = ParseVersionParam(req.params);
  const MapVersion from_body = body != nullptr ? ParseVersionField(*body) : 0;
  if (from_params != 0 && from_body != 0 && from_params != from_body) {
    ThrowInputError("version", "the ?version parameter and the body's version differ");
  }
  return service->Engine(from_params != 0 ? from_params : from_body);
}

bool HttpServer::Impl::IsSlow(const httplib::Request& req) const {
  const std::string& path = req.path;
  if (!StartsWith(path, "/api/v1/")) return false;
  if (path == "/api/v1/export") return true;
  if (path == "/api/v1/query" && req.method == "POST") return true;
  if (path == "/api/v1/search") {
    // A version named in the body may have to be loaded.
    if (req.body.find("\"version\"") != std::string::npos) return true;
    // Unfiltered embedding searches walk an index (~0.2 ms at 1e5 objects
    // with the HNSW graph: answered on the loop, which saves two thread
    // hand-overs) unless it is still being built (seconds) or the version
    // is not loaded. Filtered ones may score thousands of candidates.
    // A body that merely mentions the words only costs a hand-over.
    if (req.has_param("embedding")) return true;
    if (req.body.find("\"embedding\"") != std::string::npos) {
      if (req.body.find("\"filters\"") != std::string::npos) return true;
      try {
        return !service->Ready(ParseVersionParam(req.params), /*with_indexes=*/true);
      } catch (...) {
        return false;  // a bad ?version is refused quickly
      }
    }
  }
  if (path == "/api/v1/health" || path == "/api/v1/openapi.json") return false;
  // Everything else reads an engine: slow when that version is not loaded
  // yet (seconds for a large map).
  try {
    return !service->Ready(ParseVersionParam(req.params));
  } catch (...) {
    return false;  // a bad ?version is refused quickly
  }
}

void HttpServer::Impl::Handle(const httplib::Request& req, httplib::Response& res,
                              Clock::time_point arrival) {
  request_start = arrival;
  try {
    Respond(req, res);
  } catch (const NotFoundError& e) {
    SetError(res, 404, e.what());
  } catch (const DeadlineExceededError& e) {
    SetError(res, 503, e.what(), "deadline_exceeded");
    res.set_header("Retry-After", "1");
  } catch (const InputError& e) {
    SetError(res, 400, e.what());
  } catch (const json::exception& e) {
    SetError(res, 400, std::string("bad JSON value: ") + e.what());
  } catch (const std::exception& e) {
    spdlog::error("{} {}: internal error: {}", req.method, req.path, e.what());
    SetError(res, 500, std::string("internal error: ") + e.what());
  } catch (...) {
    spdlog::error("{} {}: internal error (unknown exception)", req.method, req.path);
    SetError(res, 500, "internal error");
  }
  if (options.access_log) {
    spdlog::info("{}:{} \"{} {}\" {} {}B {:.2f}ms", req.remote_addr, req.remote_port, req.method,
                 req.target.empty() ? req.path : req.target, res.status,
                 res.content_provider_ ? res.content_length_ : res.body.size(),
                 MillisecondsSince(request_start));
  }
}

void HttpServer::Impl::Respond(const httplib::Request& req, httplib::Response& res) {
  const bool api = req.path == "/api" || StartsWith(req.path, "/api/");
  if (api && !options.token.empty()) {
    const std::string header = req.get_header_value("Authorization");
    if (!SameSecret(header, "Bearer " + options.token)) {
      SetError(res, 401,
               header.empty() ? "this server needs 'Authorization: Bearer <token>'"
                              : "wrong bearer token");
      res.set_header("WWW-Authenticate", "Bearer");
      return;
    }
  }
  static const std::string kNodePrefix = "/api/v1/nodes/";
  const bool node_path = StartsWith(req.path, kNodePrefix) &&
                         req.path.size() > kNodePrefix.size() &&
                         req.path.find('/', kNodePrefix.size()) == std::string::npos;
  const auto get = get_routes.find(req.path);
  const auto post = post_routes.find(req.path);
  if (req.method == "GET") {
    if (get != get_routes.end()) return get->second(req, res);
    if (node_path) return node_route(req, res);
    if (!api) return ServeStatic(req, res);
  } else if (req.method == "POST") {
    if (post != post_routes.end()) return post->second(req, res);
  }
  const bool known_get = get != get_routes.end() || node_path || !api;
  const bool known_post = post != post_routes.end();
  if (known_get || known_post) {
    const std::string allow = known_get && known_post ? "GET, HEAD, POST"
                              : known_get             ? "GET, HEAD"
                                                      : "POST";
    SetError(res, 405, req.method + " is not allowed on " + req.path + " (allowed: " + allow + ")");
    res.set_header("Allow", allow);
    return;
  }
  SetError(res, 404, "unknown endpoint " + req.method + " " + req.path);
}

void HttpServer::Impl::Install() {
  const int running = WorkerCount(options.max_running_queries);
  gate = std::make_unique<AdmissionGate>(std::min(running, options.threads));

  EventServerOptions front;
  front.io_threads = WorkerCount(options.io_threads);
  front.worker_threads = options.threads;
  front.max_body_bytes = options.max_body_bytes;
  front.read_timeout_s = options.read_timeout_s;
  front.write_timeout_s = options.write_timeout_s;
  front.keep_alive_timeout_s = options.keep_alive_timeout_s;
  front.max_connections = options.max_connections;
  front.listen_backlog = options.listen_backlog;
  server = std::make_unique<EventServer>(
      front,
      [this](const httplib::Request& req, httplib::Response& res, Clock::time_point arrival) {
        Handle(req, res, arrival);
      },
      [this](const httplib::Request& req) { return IsSlow(req); },
      [](int status, const std::string& message, httplib::Response& res) {
        SetError(res, status, message);
      });

  get_routes["/api/v1/health"] = [this](const httplib::Request&, httplib::Response& res) {
    SetJson(res, {{"status", "ok"},
                  {"latest_version", service->Latest()},
                  {"uptime_s", std::chrono::duration<double>(Clock::now() - started).count()}});
  };

  get_routes["/api/v1/map"] = [this](const httplib::Request& req, httplib::Response& res) {
    const auto engine = EngineFor(req, nullptr);
    SetJson(res, MapInfoJson(service->store(), *engine));
  };

  get_routes["/api/v1/openapi.json"] = [](const httplib::Request&, httplib::Response& res) {
    SetJson(res, OpenApiDocument());
  };

  get_routes["/api/v1/nodes"] = [this](const httplib::Request& req, httplib::Response& res) {
    const auto engine = EngineFor(req, nullptr);
    json answer = RunList(*engine, req.params, RequestDeadline());
    answer["took_ms"] = MillisecondsSince(request_start);
    SetJson(res, answer);
  };

  node_route = [this](const httplib::Request& req, httplib::Response& res) {
    static const size_t kPrefix = std::string("/api/v1/nodes/").size();
    const NodeId id = ParseNodeId(req.path.substr(kPrefix), "node id");
    bool embedding = false;
    for (const auto& [name, value] : req.params) {
      if (name == "embedding") {
        embedding = value.empty() || value == "1" || value == "true";
      } else if (name != "version") {
        ThrowInputError(name, "unknown parameter (expected version, embedding)");
      }
    }
    const auto engine = EngineFor(req, nullptr);
    SetJson(res, RunLookup(*engine, id, embedding));
  };

  const auto search = [this](const httplib::Request& req, httplib::Response& res,
                             const json& body) {
    const Deadline deadline = RequestDeadline();
    // Embedding searches on worker threads (IsSlow: the index may still be
    // built) pass the gate in arrival order; on a loop thread (one per
    // core) they are bounded already, and must not wait for a pass.
    std::optional<AdmissionGate::Pass> pass;
    if (body.contains("embedding") && !EventServer::OnLoopThread()) {
      pass.emplace(*gate, deadline, "search");
    }
    const auto engine = EngineFor(req, &body);
    json answer = RunSearch(*engine, body, deadline);
    answer["took_ms"] = MillisecondsSince(request_start);
    SetJson(res, answer);
  };
  get_routes["/api/v1/search"] = [search](const httplib::Request& req, httplib::Response& res) {
    search(req, res, SearchParamsToJson(req.params));
  };
  post_routes["/api/v1/search"] = [search](const httplib::Request& req, httplib::Response& res) {
    search(req, res, ParseBody(req));
  };

  post_routes["/api/v1/query"] = [this](const httplib::Request& req, httplib::Response& res) {
    const json body = ParseBody(req);
    const Deadline deadline = RequestDeadline();
    const AdmissionGate::Pass pass(*gate, deadline, "query");
    const auto engine = EngineFor(req, &body);
    json answer = RunRelation(*engine, body, deadline);
    answer["took_ms"] = MillisecondsSince(request_start);
    SetJson(res, answer);
  };

  get_routes["/api/v1/export"] = [this](const httplib::Request& req, httplib::Response& res) {
    ServeExport(req, res);
  };
}

void HttpServer::Impl::ServeStatic(const httplib::Request& req, httplib::Response& res) const {
  if (web_root.empty()) {
    SetError(res, 404,
             "no web viewer is served (start mcoo serve with --web DIR); the API is "
             "under /api/v1");
    return;
  }
  // req.path is already percent-decoded, so "%2e%2e" arrives as "..".
  const std::string& path = req.path;
  if (path.empty() || path.front() != '/' || path.find('\0') != std::string::npos ||
      path.find('\\') != std::string::npos) {
    SetError(res, 400, "bad path");
    return;
  }
  for (const std::string& part : Split(path.substr(1), '/')) {
    if (part == "..") {
      SetError(res, 403, "path leaves the web root");
      return;
    }
  }
  std::string relative = path.substr(1);
  if (relative.empty() || relative.back() == '/') relative += "index.html";
  std::error_code error;
  // Resolves symlinks: a link pointing outside the root is refused too.
  const fs::path file = fs::weakly_canonical(web_root / relative, error);
  const std::string root_prefix = web_root.string() + "/";
  if (error || file.string().compare(0, root_prefix.size(), root_prefix) != 0) {
    SetError(res, error ? 404 : 403, error ? "not found: " + path : "path leaves the web root");
    return;
  }
  if (!fs::is_regular_file(file, error)) {
    SetError(res, 404, "not found: " + path);
    return;
  }
  std::ifstream stream(file, std::ios::binary);
  std::string content((std::istreambuf_iterator<char>(stream)), std::istreambuf_iterator<char>());
  if (!stream.good() && !stream.eof()) {
    SetError(res, 500, "cannot read " + path);
    return;
  }
  res.status = 200;
  res.set_content(content, ContentTypeOf(file));
}

void HttpServer::Impl::ServeExport(const httplib::Request& req, httplib::Response& res) const {
  static const std::set<std::string> kAllowed = {"format",     "version",    "layer", "session",
                                                 "ellipsoids", "embeddings", "points"};
  for (const auto& [name, value] : req.params) {
    if (kAllowed.count(name) == 0) {
      ThrowInputError(name,
                      "unknown parameter (expected format, version, layer, session, "
                      "ellipsoids, embeddings, points)");
    }
  }
  if (!req.has_param("format")) ThrowInputError("format", "missing (json, ply, glb, tum, kitti)");
  const ExportFormat format = ParseExportFormat(req.get_param_value("format"), "format");
  if (format == ExportFormat::kOctomap) {
    ThrowInputError("format", "octomap is not served over HTTP (use mcoo export)");
  }
  const auto flag = [&](const char* name) {
    if (!req.has_param(name)) return false;
    const std::string value = ToLower(req.get_param_value(name));
    if (value.empty() || value == "1" || value == "true") return true;
    if (value == "0" || value == "false") return false;
    ThrowInputError(name, "must be true or false, got '" + value + "'");
  };
  ExportOptions options;
  if (req.has_param("layer")) {
    for (const std::string& name : Split(req.get_param_value("layer"), ',')) {
      const std::optional<Layer> layer = ParseLayer(ToLower(Trim(name)));
      if (!layer) ThrowInputError("layer", "unknown layer '" + name + "'");
      options.layers.push_back(*layer);
    }
  }
  if (req.has_param("session")) options.session = req.get_param_value("session");
  options.ply_ellipsoids = flag("ellipsoids");
  options.json.embedding = flag("embeddings");
  options.json.points = flag("points");
  const auto engine = EngineFor(req, nullptr);
  options.source_version = engine->version();

  std::random_device random;
  const fs::path path =
      fs::temp_directory_path() / ("mcoo-export-" + std::to_string(random()) + "-" +
                                   std::to_string(random()) + "." + ExportExtension(format));
  try {
    ExportMap(engine->graph(), format, path.string(), options);
  } catch (...) {
    std::error_code ignored;
    fs::remove(path, ignored);
    throw;
  }
  std::error_code error;
  const uintmax_t size = fs::file_size(path, error);
  if (error) throw std::runtime_error("export wrote no file");
  auto stream = std::make_shared<std::ifstream>(path, std::ios::binary);
  res.status = 200;
  res.set_header("Content-Disposition", "attachment; filename=\"map-v" +
                                            std::to_string(engine->version()) + "." +
                                            ExportExtension(format) + "\"");
  res.set_content_provider(
      static_cast<size_t>(size), ExportContentType(format),
      [stream](size_t offset, size_t length, httplib::DataSink& sink) {
        std::array<char, 1 << 16> buffer;
        stream->seekg(static_cast<std::streamoff>(offset));
        const size_t chunk = std::min(length, buffer.size());
        stream->read(buffer.data(), static_cast<std::streamsize>(chunk));
        const auto got = static_cast<size_t>(stream->gcount());
        if (got == 0) return false;
        return sink.write(buffer.data(), got);
      },
      [path](bool /*success*/) {
        std::error_code ignored;
        fs::remove(path, ignored);
      });
}

HttpServer::HttpServer(std::unique_ptr<MapService> service, HttpServerOptions options)
    : impl_(std::make_unique<Impl>()) {
  if (!service) ThrowInputError("HttpServer", "no map service given");
  options.Check();
  impl_->service = std::move(service);
  impl_->options = std::move(options);
  if (!impl_->options.web_root.empty()) {
    std::error_code error;
    const fs::path root = fs::canonical(impl_->options.web_root, error);
    if (error || !fs::is_directory(root)) {
      ThrowInputError(impl_->options.web_root, "the web root is not a directory");
    }
    impl_->web_root = root;
  }
  impl_->Install();
}

HttpServer::~HttpServer() {
  Stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

int HttpServer::Bind() {
  if (impl_->bound) return impl_->port;
  const HttpServerOptions& options = impl_->options;
  if (!IsLoopbackHost(options.host) && options.token.empty()) {
    ThrowInputError("--host", "'" + options.host +
                                  "' is not a loopback address: serving beyond this machine "
                                  "needs a bearer token (--token)");
  }
  impl_->port = impl_->server->Bind(options.host, options.port);
  impl_->bound = true;
  return impl_->port;
}

void HttpServer::Serve() {
  Bind();
  impl_->server->Serve();
}

int HttpServer::Start() {
  const int port = Bind();
  impl_->thread = std::thread([this] { impl_->server->Serve(); });
  const auto deadline = Clock::now() + std::chrono::seconds(10);
  while (!impl_->server->running() && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return port;
}

void HttpServer::Stop() {
  impl_->server->Stop();
  if (impl_->thread.joinable() && impl_->thread.get_id() != std::this_thread::get_id()) {
    impl_->thread.join();
  }
}

int HttpServer::port() const { return impl_->port; }
const HttpServerOptions& HttpServer::options() const { return impl_->options; }
MapService& HttpServer::service() { return *impl_->service; }

}  // namespace mcoo::query
