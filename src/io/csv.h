// CSV tables as plumb reads and writes them, with exact error locations.
//
// Reading: the first line that is neither empty nor a comment (first non-blank character '#')
// is the header. Fields are separated by commas and trimmed of blanks; a field may be quoted
// with double quotes ("" inside quotes is a literal quote). Every row must have as many fields
// as the header. Columns are looked up by name; unknown columns are kept and ignored.
//
//   CsvTable t = read_csv("points.csv");          // throws InputError on a malformed file
//   size_t x = t.require("x");                    // "points.csv: no column 'x' (header: ...)"
//   double v = t.number(row, x);                  // "points.csv:17: column 'x': 'abc' is ..."
//
// Writing goes to a temporary file beside the target that replaces the target only on
// commit(), so a failed run never leaves a half-written output. "-" means standard output.
#pragma once

#include <cstdio>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace plumb::io {

// Bad input from a file or the user: the message is complete and ready to print.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class CsvTable {
 public:
  // `path` is used in messages only.
  static CsvTable parse(std::string_view text, std::string path);

  const std::string& path() const { return path_; }
  const std::vector<std::string>& columns() const { return columns_; }
  size_t rows() const { return cells_.size(); }
  // 1-based line of the source file that holds row `row`.
  int line(size_t row) const { return lines_[row]; }

  std::optional<size_t> find(std::string_view name) const;
  // The column's index, or InputError naming the file, the column and the header found.
  size_t require(std::string_view name) const;

  const std::string& text(size_t row, size_t col) const { return cells_[row][col]; }
  // A finite number, or InputError naming file:line, the column and the text found.
  double number(size_t row, size_t col) const;
  // "file:line" of a row, for messages made by callers.
  std::string where(size_t row) const;

 private:
  std::string path_;
  std::vector<std::string> columns_;
  std::vector<std::vector<std::string>> cells_;
  std::vector<int> lines_;
};

// Reads and parses a file; InputError if it cannot be opened or is malformed.
CsvTable read_csv(const std::string& path);

// The whole content of a file, or InputError saying why not.
std::string read_text_file(const std::string& path);

// Writes `text` to `path` through a temporary file and a rename.
void write_file_atomic(const std::string& path, std::string_view text);

// Shortest text that reads back to the same double (%.17g trimmed by round trip).
std::string format_number(double value);
// Fixed number of significant digits, for human-readable columns.
std::string format_number(double value, int significant_digits);

class CsvWriter {
 public:
  CsvWriter(std::string path, const std::vector<std::string>& columns);
  ~CsvWriter();
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;

  void comment(std::string_view text);  // a "# text" line
  void row(const std::vector<std::string>& fields);
  // Flushes and moves the temporary file onto the target. Without it, nothing is written.
  void commit();

 private:
  std::string path_;
  std::string tmp_path_;
  FILE* out_ = nullptr;
  size_t width_;
  bool committed_ = false;
};

}  // namespace plumb::io
