#include "cli/app.h"

namespace mcoo::cli {

void RegisterRunCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "run", "Run multi-camera SLAM on a sequence and write a map",
                         "the SLAM pipeline (mcoo run)");
}

}  // namespace mcoo::cli
