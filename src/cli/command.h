// The `plumb` command line: a registry of subcommands.
//
// Each subcommand lives in its own src/cli/<name>_cmd.cc and registers itself at static
// initialisation:
//
//   namespace {
//   const bool registered = plumb::cli::register_command(
//       "apply", "apply a calibration to a CSV file", [](CLI::App& app) {
//         auto opts = std::make_shared<Options>();
//         app.add_option("--cal", opts->cal, "calibration file")->required();
//         return [opts] { return run(*opts); };   // called after parsing; returns exit code
//       });
//   }
//
// A command reports bad input by throwing plumb::io::InputError (or CommandError) with a
// complete message; main prints "plumb <command>: <message>" and exits with status 1.
// Nested subcommands (`plumb pointing fit`) are added either by the setup function itself with
// app.add_subcommand() (its action then dispatches on which one was chosen), or from another
// file by registering the name "pointing campaign": such an entry becomes a subcommand of the
// registered parent "pointing", and when it is chosen its own action runs instead of the
// parent's.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <stdexcept>
#include <string>

namespace plumb::cli {

using Action = std::function<int()>;
using Setup = std::function<Action(CLI::App&)>;

// An error the command detected itself (a bad combination of flags, a failed fit).
class CommandError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

bool register_command(std::string name, std::string help, Setup setup);

// One line of a long-running command's log on standard error: UTC timestamp, "plumb <command>:",
// the text (plumb bridge, plumb alpaca).
void log_line(const char* command, const std::string& line);

// Builds the whole `plumb` application, parses argv, runs the chosen command.
int run_main(int argc, char** argv);

}  // namespace plumb::cli
