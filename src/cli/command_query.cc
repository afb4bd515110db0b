#include "cli/app.h"

namespace mcoo::cli {

void RegisterQueryCommand(CLI::App& app, CommandContext& context) {
  RegisterPlannedCommand(app, context, "query",
                         "Search a map by text or embedding, or ask relational queries",
                         "the query engine (mcoo query)");
}

}  // namespace mcoo::cli
