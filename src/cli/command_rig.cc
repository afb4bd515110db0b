#include "cli/app.h"

namespace mcoo::cli {

void RegisterRigCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "rig", "placeholder", "mcoo rig");
}

}  // namespace mcoo::cli
