#include "cli/app.h"

namespace mcoo::cli {

void RegisterSynthCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "synth",
                         "Render the synthetic surround-view world to a sequence folder",
                         "the synthetic world (mcoo synth)");
}

}  // namespace mcoo::cli
