#include "cli/app.h"

namespace mcoo::cli {

void RegisterServeCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "serve",
                         "Serve a map over HTTP (/api/v1) with the web viewer",
                         "the HTTP server (mcoo serve)");
}

}  // namespace mcoo::cli
