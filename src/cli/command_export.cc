#include "cli/app.h"

namespace mcoo::cli {

void RegisterExportCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "export",
                         "Export a map to PLY, glTF, OctoMap, TUM/KITTI or JSON",
                         "map export (mcoo export)");
}

}  // namespace mcoo::cli
