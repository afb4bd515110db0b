#pragma once

#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace CLI {
class App;
}

namespace mcoo::cli {

// State shared by all subcommands of one invocation. Commands write results to
// `out` (human text by default, one JSON document with --json) and nothing but
// progress and logs to `err`.
struct CommandContext {
  std::ostream* out = nullptr;
  std::ostream* err = nullptr;
  bool json = false;                // --json: machine output on `out`
  int verbosity = 0;                // -v (debug), -vv (trace)
  int exit_code = 0;                // set by a command that wants a non-zero exit without an error
  bool stderr_is_terminal = false;  // progress bars only draw on a terminal

  std::ostream& Out() const { return *out; }
  std::ostream& Err() const { return *err; }
  // Writes a JSON document (pretty, newline-terminated) to `out`.
  void PrintJson(const nlohmann::json& document) const;
};

// `value` with exactly `decimals` digits after the point ("3.14"), for
// human-readable command output.
std::string Fixed(double value, int decimals);

// Adds --json and -v/--verbose to a (sub)command, bound to the context.
void AddCommonFlags(CLI::App* command, CommandContext* context);

// Each subcommand file defines one registration function that adds its
// subcommand to `app`, with callbacks that capture `context`. Callbacks throw
// InputError for bad input and NotImplementedError for missing features.
void RegisterSynthCommand(CLI::App& app, CommandContext& context);
void RegisterRunCommand(CLI::App& app, CommandContext& context);
void RegisterEvalCommand(CLI::App& app, CommandContext& context);
void RegisterInfoCommand(CLI::App& app, CommandContext& context);
void RegisterLogCommand(CLI::App& app, CommandContext& context);
void RegisterExportCommand(CLI::App& app, CommandContext& context);
void RegisterMergeCommand(CLI::App& app, CommandContext& context);
void RegisterQueryCommand(CLI::App& app, CommandContext& context);
void RegisterServeCommand(CLI::App& app, CommandContext& context);
void RegisterRigCommand(CLI::App& app, CommandContext& context);

// Registers a subcommand whose implementation has not landed yet: it accepts
// any arguments, says what is missing and exits with code 3.
void RegisterPlannedCommand(CLI::App& app, CommandContext& context, const std::string& name,
                            const std::string& description, const std::string& missing);

// Runs `mcoo` with the given arguments (without the program name) and returns
// the exit code. Errors are reported as one line "mcoo <command>: error: ..."
// on `err`. Tests call this directly.
int RunMcoo(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
            bool stderr_is_terminal = false);

}  // namespace mcoo::cli
