#include "cli/command.h"

#include <cstdio>
#include <map>
#include <memory>

#include "io/csv.h"

namespace plumb::cli {
namespace {

struct Entry {
  std::string help;
  Setup setup;
};

std::map<std::string, Entry>& registry() {
  static std::map<std::string, Entry> commands;
  return commands;
}

}  // namespace

bool register_command(std::string name, std::string help, Setup setup) {
  registry().emplace(std::move(name), Entry{std::move(help), std::move(setup)});
  return true;
}

int run_main(int argc, char** argv) {
  CLI::App app{"plumb: MEMS accelerometers as an absolute position sensor for telescope mounts"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "plumb 0.1.0");
  std::map<CLI::App*, std::pair<std::string, Action>> actions;
  for (auto& [name, entry] : registry()) {
    CLI::App* sub = app.add_subcommand(name, entry.help);
    actions[sub] = {name, entry.setup(*sub)};
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  for (auto& [sub, named] : actions) {
    if (!sub->parsed()) continue;
    try {
      return named.second();
    } catch (const io::InputError& e) {
      std::fprintf(stderr, "plumb %s: %s\n", named.first.c_str(), e.what());
      return 1;
    } catch (const CommandError& e) {
      std::fprintf(stderr, "plumb %s: %s\n", named.first.c_str(), e.what());
      return 1;
    }
  }
  return 2;
}

}  // namespace plumb::cli
