// `plumb calibrate --mount`: the self-calibration of one mount campaign (calibrate_mount_cmd.cc;
// docs/calibration.md, "Self-calibration on the mount"; files: docs/formats.md,
// "Self-calibration outputs"). calibrate_cmd.cc parses the flags and calls run().
#pragma once

#include <string>
#include <vector>

namespace plumb::cli::calibrate_mount {

struct Args {
  // A campaign's file prefix (FILE of `plumb campaign mount --out FILE`: FILE-node<ID>.csv) or
  // its two files, the tube sensor's first.
  std::vector<std::string> inputs;
  std::vector<int> nodes;  // --sensors TUBE,HOUR with a prefix (default: the two files found)
  std::string refs;        // optional plate-solved references (`plumb pointing refs`)
  std::string out_dir;
};

int run(const Args& args);

}  // namespace plumb::cli::calibrate_mount
