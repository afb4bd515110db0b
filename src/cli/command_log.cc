#include "cli/app.h"

namespace mcoo::cli {

void RegisterLogCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "log",
                         "List the versions committed to a map",
                         "the map store (mcoo log)");
}

}  // namespace mcoo::cli
