// Helpers shared by the CLI tests (the plumb_cli_test executable, which defines PLUMB_EXE and
// PLUMB_BINARY_DIR): run the built `plumb` as a user would, and give each test a clean folder.
//
//   std::string out;
//   int rc = plumb::cli::test::run_plumb("calibrate --sphere s.csv --out c.json", &out);
//   std::filesystem::path d = plumb::cli::test::scratch("calibrate", "ok");
//   EXPECT_EQ(plumb::cli::test::comment_after_header("out.csv"), "");
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace plumb::cli::test {

// Runs PLUMB_EXE with `args` (shell words) and returns its exit status (-1 if it did not exit);
// its standard output and standard error, interleaved as written, go to *out.
inline int run_plumb(const std::string& args, std::string* out) {
  const std::string cmd = std::string(PLUMB_EXE) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  out->clear();
  if (!p) return -1;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out->append(buf, n);
  const int status = pclose(p);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// An empty folder <build>/test-scratch/<group>/<name>, made afresh.
inline std::filesystem::path scratch(const std::string& group, const std::string& name) {
  const std::filesystem::path d =
      std::filesystem::path(PLUMB_BINARY_DIR) / "test-scratch" / group / name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// docs/formats.md: a CSV that plumb writes has its '#' comment lines only before the header.
// Returns "" if so, else "file:line: text" of the first comment after the header (or that the
// file has no header).
inline std::string comment_after_header(const std::string& path) {
  std::ifstream f(path);
  bool header = false;
  int line_no = 0;
  for (std::string line; std::getline(f, line);) {
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;
    if (line[first] != '#') {
      header = true;
    } else if (header) {
      return path + ":" + std::to_string(line_no) + ": " + line;
    }
  }
  return header ? "" : path + ": no header";
}

}  // namespace plumb::cli::test
