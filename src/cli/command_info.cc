#include "cli/app.h"

namespace mcoo::cli {

void RegisterInfoCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "info",
                         "Summarize a map: layers, counts, sessions, versions",
                         "the map store (mcoo info)");
}

}  // namespace mcoo::cli
