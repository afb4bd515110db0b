// `mcoo log`: the versions committed to a map, oldest first.

#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "graph/store/map_store.h"
#include "graph/util/time_format.h"

namespace mcoo::cli {
namespace {

struct LogFlags {
  std::string map;
};

}  // namespace

void RegisterLogCommand(CLI::App& app, CommandContext& context) {
  auto flags = std::make_shared<LogFlags>();
  CLI::App* command = app.add_subcommand("log", "List the versions committed to a map");
  AddCommonFlags(command, &context);
  command->add_option("--map", flags->map, "Map directory")->required();

  command->callback([flags, &context]() {
    const std::unique_ptr<MapStore> store = MapStore::Open(flags->map);
    const std::vector<VersionInfo> log = store->Log();
    if (context.json) {
      nlohmann::json versions = nlohmann::json::array();
      for (const VersionInfo& version : log) versions.push_back(version.ToJson());
      context.PrintJson({{"map", store->path()},
                         {"latest_version", store->latest_version()},
                         {"versions", versions}});
      return;
    }
    std::ostream& out = context.Out();
    if (log.empty()) {
      out << store->path() << ": no versions yet\n";
      return;
    }
    char line[512];
    std::snprintf(line, sizeof(line), "%-8s %-20s %-8s %-16s %8s %8s %17s %17s  %s\n", "version",
                  "time (UTC)", "command", "session", "nodes", "edges", "nodes +written/-",
                  "edges +written/-", "message");
    out << line;
    for (const VersionInfo& version : log) {
      const std::string nodes_delta = "+" + std::to_string(version.nodes_written) + "/-" +
                                      std::to_string(version.nodes_removed);
      const std::string edges_delta = "+" + std::to_string(version.edges_written) + "/-" +
                                      std::to_string(version.edges_removed);
      std::snprintf(line, sizeof(line), "%-8llu %-20s %-8s %-16s %8zu %8zu %17s %17s  %s\n",
                    static_cast<unsigned long long>(version.version),
                    FormatUtcTime(version.time_ns).c_str(), version.command.c_str(),
                    version.session.empty() ? "-" : version.session.c_str(), version.node_count,
                    version.edge_count, nodes_delta.c_str(), edges_delta.c_str(),
                    version.message.c_str());
      std::string text = line;
      // No trailing blanks when the message is empty.
      while (text.size() >= 2 && text[text.size() - 2] == ' ') text.erase(text.size() - 2, 1);
      out << text;
    }
  });
}

}  // namespace mcoo::cli
