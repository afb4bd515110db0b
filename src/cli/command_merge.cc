#include "cli/app.h"

namespace mcoo::cli {

void RegisterMergeCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "merge", "Fuse maps from several sessions into one",
                         "map merging (mcoo merge)");
}

}  // namespace mcoo::cli
