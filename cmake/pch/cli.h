// Precompiled for the `plumb` command (src/cli, PLUMB_PCH): the library set plus CLI11 and
// nlohmann-json, which every subcommand parses with.
#pragma once

#include "lib.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
