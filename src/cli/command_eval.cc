#include "cli/app.h"

namespace mcoo::cli {

void RegisterEvalCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "eval", "placeholder", "mcoo eval");
}

}  // namespace mcoo::cli
