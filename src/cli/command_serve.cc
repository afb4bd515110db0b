// `mcoo serve`: the HTTP query server (/api/v1, docs/http_api.md) over a map,
// with the web viewer's static files at /. Runs until SIGINT or SIGTERM.

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "query/http_server.h"
#include "query/map_service.h"

namespace mcoo::cli {
namespace {

namespace fs = std::filesystem;

struct ServeFlags {
  std::string map;
  std::string host = "127.0.0.1";
  std::string port = "8080";
  std::string token;
  std::optional<std::string> web;
  bool no_web = false;
  std::string threads = "8";
  std::string io_threads = "0";
  std::string max_connections = "4096";
  std::string max_body = "1048576";
  std::string refresh = "1";
  std::string deadline_ms = "2000";
  std::string backlog = "1024";
  std::string max_running = "0";
  std::string index = "hnsw";
  std::string index_cache;
  bool no_access_log = false;
};

// Set by the signal handler (only a lock-free atomic store: async-signal
// safe); a watcher thread turns it into HttpServer::Stop().
std::atomic<int> stop_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);

extern "C" void OnStopSignal(int signal_number) { stop_signal.store(signal_number); }

long long IntegerFlag(const std::string& text, const std::string& flag, long long min,
                      long long max) {
  const std::optional<long long> value = ParseInt(text);
  if (!value || *value < min || *value > max) {
    ThrowInputError(flag, "must be an integer in [" + std::to_string(min) + ", " +
                              std::to_string(max) + "], got '" + text + "'");
  }
  return *value;
}

// The viewer to serve when --web is not given: web/ in the working
// directory, else the repository's web/ next to the build tree of this
// binary (build/src/cli/mcoo -> web/), when it holds an index.html.
std::string DefaultWebRoot() {
  std::error_code error;
  std::vector<fs::path> candidates = {fs::current_path(error) / "web"};
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  if (!error) {
    fs::path dir = exe.parent_path();
    for (int up = 0; up < 5 && !dir.empty(); ++up, dir = dir.parent_path()) {
      candidates.push_back(dir / "web");
    }
  }
  for (const fs::path& candidate : candidates) {
    if (fs::is_regular_file(candidate / "index.html", error)) return candidate.string();
  }
  return "";
}

}  // namespace

void RegisterServeCommand(CLI::App& app, CommandContext& context) {
  auto flags = std::make_shared<ServeFlags>();
  CLI::App* command =
      app.add_subcommand("serve", "Serve a map over HTTP (/api/v1) with the web viewer");
  AddCommonFlags(command, &context);
  command->add_option("--map", flags->map, "Map directory")->required();
  command
      ->add_option("--host", flags->host, "Address to bind (non-loopback addresses need --token)")
      ->capture_default_str();
  command->add_option("--port", flags->port, "TCP port (0: any free port)")->capture_default_str();
  command->add_option("--token", flags->token,
                      "Require 'Authorization: Bearer TOKEN' on every /api request");
  command->add_option("--web", flags->web,
                      "Static files at / (default: the repository's web/ when present)");
  command->add_flag("--no-web", flags->no_web, "Serve the API only");
  command
      ->add_option("--threads", flags->threads,
                   "Worker threads for embedding searches, relational queries and exports")
      ->capture_default_str();
  command
      ->add_option("--io-threads", flags->io_threads,
                   "Event-loop threads reading and answering requests (0: one per core)")
      ->capture_default_str();
  command
      ->add_option("--max-connections", flags->max_connections,
                   "Open connections at most; more are answered 503")
      ->capture_default_str();
  command->add_option("--max-body", flags->max_body, "Largest request body in bytes")
      ->capture_default_str();
  command
      ->add_option("--refresh", flags->refresh,
                   "Seconds between checks for newly committed versions")
      ->capture_default_str();
  command
      ->add_option("--deadline-ms", flags->deadline_ms,
                   "Compute time one query may take before it is answered 503")
      ->capture_default_str();
  command
      ->add_option("--max-running", flags->max_running,
                   "Embedding searches and relational queries computing at once, the rest wait in arrival order (0: one per core)")
      ->capture_default_str();
  command
      ->add_option("--backlog", flags->backlog,
                   "Pending-connection queue of the listening socket")
      ->capture_default_str();
  command
      ->add_option("--index", flags->index,
                   "Embedding index: hnsw (fastest searches), kmeans (builds ~4x faster) or kdtree")
      ->capture_default_str();
  command->add_option("--index-cache", flags->index_cache,
                      "Keep built embedding indexes in this folder and load them at the next "
                      "start instead of building them");
  command->add_flag("--no-access-log", flags->no_access_log, "No log line per request");

  command->callback([flags, &context]() {
    query::HttpServerOptions options;
    options.host = flags->host;
    options.port = static_cast<int>(IntegerFlag(flags->port, "--port", 0, 65535));
    options.token = flags->token;
    options.threads = static_cast<int>(IntegerFlag(flags->threads, "--threads", 1, 256));
    options.io_threads = static_cast<int>(IntegerFlag(flags->io_threads, "--io-threads", 0, 256));
    options.max_connections =
        static_cast<int>(IntegerFlag(flags->max_connections, "--max-connections", 1, 1000000));
    options.max_body_bytes =
        static_cast<size_t>(IntegerFlag(flags->max_body, "--max-body", 1, 1LL << 32));
    options.request_deadline_ms =
        static_cast<int>(IntegerFlag(flags->deadline_ms, "--deadline-ms", 1, 3600 * 1000));
    options.max_running_queries =
        static_cast<int>(IntegerFlag(flags->max_running, "--max-running", 0, 256));
    options.listen_backlog = static_cast<int>(IntegerFlag(flags->backlog, "--backlog", 1, 65535));
    options.access_log = !flags->no_access_log;
    if (flags->no_web && flags->web) ThrowInputError("--web", "conflicts with --no-web");
    if (!flags->no_web) options.web_root = flags->web ? *flags->web : DefaultWebRoot();

    query::MapServiceOptions service_options;
    const std::optional<double> refresh = ParseDouble(flags->refresh);
    if (!refresh || *refresh < 0.0) {
      ThrowInputError("--refresh",
                      "must be a number of seconds >= 0, got '" + flags->refresh + "'");
    }
    service_options.refresh_interval_s = *refresh;
    service_options.warm_up = true;
    const std::optional<EmbeddingIndexAlgorithm> algorithm =
        ParseEmbeddingIndexAlgorithm(flags->index);
    if (!algorithm) {
      ThrowInputError("--index", "must be hnsw, kmeans or kdtree, got '" + flags->index + "'");
    }
    service_options.index.algorithm = *algorithm;
    service_options.index_cache_dir = flags->index_cache;

    auto service = query::MapService::Open(flags->map, service_options);
    const MapVersion latest = service->Latest();
    // Load the latest version (and start its index build) before serving.
    if (latest != 0) service->Engine();
    query::HttpServer server(std::move(service), options);
    const int port = server.Bind();

    // Access-log lines are info-level; the CLI logs warnings only unless -v.
    if (options.access_log && spdlog::default_logger()->level() > spdlog::level::info) {
      spdlog::default_logger()->set_level(spdlog::level::info);
    }
    const std::string url = "http://" + flags->host + ":" + std::to_string(port);
    if (context.json) {
      context.PrintJson({{"url", url},
                         {"api", url + "/api/v1"},
                         {"map", flags->map},
                         {"latest_version", latest},
                         {"web", options.web_root.empty() ? nlohmann::json(nullptr)
                                                          : nlohmann::json(options.web_root)},
                         {"token", !options.token.empty()}});
    } else {
      context.Out() << "serving " << flags->map << " (latest version " << latest << ") at " << url
                    << "/  (API " << url << "/api/v1"
                    << (options.web_root.empty() ? ", no web viewer"
                                                 : ", web viewer from " + options.web_root)
                    << (options.token.empty() ? "" : ", bearer token required")
                    << "); Ctrl-C stops\n";
    }
    context.Out().flush();

    stop_signal.store(0);
    struct sigaction action {};
    action.sa_handler = OnStopSignal;
    sigemptyset(&action.sa_mask);
    struct sigaction previous_int {};
    struct sigaction previous_term {};
    sigaction(SIGINT, &action, &previous_int);
    sigaction(SIGTERM, &action, &previous_term);
    std::atomic<bool> served{false};
    std::thread watcher([&]() {
      while (!served.load()) {
        // Repeated until Serve() returns: a signal that came before the
        // server started listening must still stop it.
        if (stop_signal.load() != 0) server.Stop();
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    });
    server.Serve();
    served.store(true);
    watcher.join();
    sigaction(SIGINT, &previous_int, nullptr);
    sigaction(SIGTERM, &previous_term, nullptr);
    const int signal_number = stop_signal.exchange(0);
    spdlog::info("server stopped{}",
                 signal_number != 0 ? " by signal " + std::to_string(signal_number) : "");
    if (!context.json) {
      context.Out() << "stopped"
                    << (signal_number == SIGINT    ? " (SIGINT)"
                        : signal_number == SIGTERM ? " (SIGTERM)"
                                                   : "")
                    << "\n";
    }
  });
}

}  // namespace mcoo::cli
