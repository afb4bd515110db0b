#include <cstdio>
#include "cli/app.h"

#include <exception>
#include <iostream>
#include <sstream>

#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "graph/util/error.h"

namespace mcoo::cli {

void CommandContext::PrintJson(const nlohmann::json& document) const {
  Out() << document.dump(2) << "\n";
}

void AddCommonFlags(CLI::App* command, CommandContext* context) {
  command->add_flag("--json", context->json, "Machine-readable JSON output on stdout");
  command->add_flag("-v,--verbose", context->verbosity,
                    "More log output on stderr (-v debug, -vv trace)");
}

void RegisterPlannedCommand(CLI::App& app, CommandContext& context, const std::string& name,
                            const std::string& description, const std::string& missing) {
  CLI::App* command = app.add_subcommand(name, description + " [not implemented yet]");
  AddCommonFlags(command, &context);
  command->allow_extras();
  command->fallthrough(false);
  command->callback([missing]() { throw NotImplementedError(missing); });
}

namespace {

// The deepest subcommand that was selected, for error messages.
std::string CommandPath(const CLI::App& app) {
  std::string path = "mcoo";
  const CLI::App* current = &app;
  while (true) {
    const auto selected = current->get_subcommands();
    if (selected.empty()) break;
    current = selected.front();
    path += " " + current->get_name();
  }
  return path;
}

void ConfigureLogging(const CommandContext& context) {
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(*context.err);
  auto logger = std::make_shared<spdlog::logger>("mcoo", sink);
  logger->set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  logger->set_level(context.verbosity >= 2   ? spdlog::level::trace
                    : context.verbosity == 1 ? spdlog::level::debug
                                             : spdlog::level::warn);
  spdlog::set_default_logger(logger);
}

}  // namespace

int RunMcoo(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
            bool stderr_is_terminal) {
  CommandContext context;
  context.out = &out;
  context.err = &err;
  context.stderr_is_terminal = stderr_is_terminal;

  CLI::App app{
      "mcoo: multi-camera omnidirectional object SLAM.\n"
      "Turns synchronized images from a rig of fisheye or wide-angle cameras into a\n"
      "versioned 3D scene graph, and answers queries about it.",
      "mcoo"};
  app.require_subcommand(1);
  app.fallthrough();
  app.set_version_flag("--version", std::string("mcoo ") + MCOO_VERSION);
  app.add_flag("-v,--verbose", context.verbosity, "More log output on stderr");

  RegisterSynthCommand(app, context);
  RegisterRunCommand(app, context);
  RegisterEvalCommand(app, context);
  RegisterInfoCommand(app, context);
  RegisterLogCommand(app, context);
  RegisterExportCommand(app, context);
  RegisterMergeCommand(app, context);
  RegisterQueryCommand(app, context);
  RegisterServeCommand(app, context);
  RegisterRigCommand(app, context);

  // Logging must be set up after parsing (for -v) but before callbacks run.
  app.parse_complete_callback([&context]() { ConfigureLogging(context); });

  std::vector<std::string> reversed(args.rbegin(), args.rend());
  try {
    app.parse(reversed);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e, out, err);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e, out, err);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e, out, err);
  } catch (const CLI::ParseError& e) {
    err << CommandPath(app) << ": error: " << e.what() << "\n";
    err << "Run with --help for usage.\n";
    return 2;
  } catch (const NotImplementedError& e) {
    err << CommandPath(app) << ": error: " << e.what() << "\n";
    return 3;
  } catch (const InputError& e) {
    err << CommandPath(app) << ": error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    err << CommandPath(app) << ": internal error: " << e.what() << "\n";
    return 70;
  }
  return context.exit_code;
}

std::string Fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  return buffer;
}

}  // namespace mcoo::cli
