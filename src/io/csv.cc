#include "io/csv.h"

#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>

namespace plumb::io {
namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

std::vector<std::string> split_fields(std::string_view line, const std::string& where) {
  std::vector<std::string> fields;
  std::string field;
  size_t i = 0;
  while (true) {
    field.clear();
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    if (i < line.size() && line[i] == '"') {
      ++i;
      bool closed = false;
      while (i < line.size()) {
        if (line[i] == '"') {
          if (i + 1 < line.size() && line[i + 1] == '"') {
            field += '"';
            i += 2;
            continue;
          }
          ++i;
          closed = true;
          break;
        }
        field += line[i++];
      }
      if (!closed) throw InputError(where + ": a quoted field is not closed");
      while (i < line.size() && line[i] != ',') {
        if (line[i] != ' ' && line[i] != '\t' && line[i] != '\r')
          throw InputError(where + ": text after a closing quote");
        ++i;
      }
    } else {
      size_t start = i;
      while (i < line.size() && line[i] != ',') ++i;
      field = std::string(trim(line.substr(start, i - start)));
    }
    fields.push_back(field);
    if (i >= line.size()) break;
    ++i;  // the comma
  }
  return fields;
}

std::string join(const std::vector<std::string>& v) {
  std::string out;
  for (size_t i = 0; i < v.size(); ++i) out += (i ? "," : "") + v[i];
  return out;
}

}  // namespace

CsvTable CsvTable::parse(std::string_view text, std::string path) {
  CsvTable t;
  t.path_ = std::move(path);
  int line_no = 0;
  bool have_header = false;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    std::string_view body = trim(line);
    if (body.empty() || body.front() == '#') {
      if (end == text.size()) break;
      continue;
    }
    std::string where = t.path_ + ":" + std::to_string(line_no);
    std::vector<std::string> fields = split_fields(line, where);
    if (!have_header) {
      for (size_t i = 0; i < fields.size(); ++i) {
        if (fields[i].empty())
          throw InputError(where + ": header column " + std::to_string(i + 1) + " has no name");
        for (size_t j = 0; j < i; ++j)
          if (fields[j] == fields[i])
            throw InputError(where + ": header names column '" + fields[i] + "' twice");
      }
      t.columns_ = std::move(fields);
      have_header = true;
    } else {
      if (fields.size() != t.columns_.size())
        throw InputError(where + ": " + std::to_string(fields.size()) +
                         " fields, but the header has " + std::to_string(t.columns_.size()) + " (" +
                         join(t.columns_) + ")");
      t.cells_.push_back(std::move(fields));
      t.lines_.push_back(line_no);
    }
    if (end == text.size()) break;
  }
  if (!have_header)
    throw InputError(t.path_ + ": no header row (the file is empty or all comments)");
  return t;
}

std::optional<size_t> CsvTable::find(std::string_view name) const {
  for (size_t i = 0; i < columns_.size(); ++i)
    if (columns_[i] == name) return i;
  return std::nullopt;
}

size_t CsvTable::require(std::string_view name) const {
  if (auto i = find(name)) return *i;
  throw InputError(path_ + ": no column '" + std::string(name) +
                   "' (the header has: " + join(columns_) + ")");
}

std::string CsvTable::where(size_t row) const { return path_ + ":" + std::to_string(lines_[row]); }

double CsvTable::number(size_t row, size_t col) const {
  const std::string& s = cells_[row][col];
  std::string prefix = where(row) + ": column '" + columns_[col] + "': ";
  if (s.empty()) throw InputError(prefix + "empty field where a number is expected");
  errno = 0;
  char* end = nullptr;
  double v = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size()) throw InputError(prefix + "'" + s + "' is not a number");
  if (!std::isfinite(v))
    throw InputError(prefix + "'" + s + "' is not a finite number; fix or remove the row");
  return v;
}

Result<std::string> try_read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kUnavailable, path + ": cannot open: " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return Status(StatusCode::kUnavailable, path + ": read error");
  return ss.str();
}

std::string read_text_file(const std::string& path) {
  Result<std::string> text = try_read_text_file(path);
  if (!text.ok()) throw InputError(text.status().message());
  return std::move(text).value();
}

CsvTable read_csv(const std::string& path) {
  return CsvTable::parse(path == "-" ? std::string(std::istreambuf_iterator<char>(std::cin.rdbuf()),
                                                   std::istreambuf_iterator<char>())
                                     : read_text_file(path),
                         path == "-" ? "<stdin>" : path);
}

Result<CsvTable> try_read_csv(const std::string& path) {
  if (path != "-") {
    Result<std::string> text = try_read_text_file(path);
    if (!text.ok()) return text.status();
    try {
      return CsvTable::parse(text.value(), path);
    } catch (const InputError& e) {
      return Status(StatusCode::kInvalidInput, e.what());
    }
  }
  try {
    return read_csv(path);
  } catch (const InputError& e) {
    return Status(StatusCode::kInvalidInput, e.what());
  }
}

Status try_write_file_atomic(const std::string& path, std::string_view text) {
  if (path == "-") {
    std::fwrite(text.data(), 1, text.size(), stdout);
    std::fflush(stdout);
    return Status::Ok();
  }
  std::string tmp = path + ".tmp." + std::to_string(::getpid());
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) return Status(StatusCode::kUnavailable, path + ": cannot write: " + std::strerror(errno));
  bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  ok = (std::fflush(f) == 0) && ok;
  ok = (::fsync(::fileno(f)) == 0) && ok;
  ok = (std::fclose(f) == 0) && ok;
  if (!ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    return Status(StatusCode::kUnavailable, path + ": cannot write: " + why);
  }
  return Status::Ok();
}

void write_file_atomic(const std::string& path, std::string_view text) {
  Status s = try_write_file_atomic(path, text);
  if (!s.ok()) throw InputError(s.message());
}

std::string format_number(double value) {
  char buf[40];
  for (int digits = 6; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, value);
    if (std::strtod(buf, nullptr) == value) break;
  }
  return buf;
}

std::string format_number(double value, int significant_digits) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.*g", significant_digits, value);
  return buf;
}

CsvWriter::CsvWriter(std::string path, const std::vector<std::string>& columns,
                     const std::vector<std::string>& comments, CsvWriteMode mode)
    : path_(std::move(path)), width_(columns.size()), mode_(mode) {
  if (path_ == "-") {
    out_ = stdout;
  } else {
    if (mode_ == CsvWriteMode::kAtomic) tmp_path_ = path_ + ".tmp." + std::to_string(::getpid());
    const std::string& target = mode_ == CsvWriteMode::kAtomic ? tmp_path_ : path_;
    out_ = std::fopen(target.c_str(), "wb");
    if (!out_) throw InputError(path_ + ": cannot write: " + std::strerror(errno));
  }
  for (const std::string& c : comments) {
    size_t begin = 0;
    for (;;) {
      const size_t end = c.find('\n', begin);
      const std::string_view part = std::string_view(c).substr(begin, end - begin);
      std::fprintf(out_, "# %.*s\n", static_cast<int>(part.size()), part.data());
      if (end == std::string::npos) break;
      begin = end + 1;
    }
  }
  write_line(columns);
  flush_stream();
}

CsvWriter::~CsvWriter() {
  if (out_ && out_ != stdout) {
    std::fclose(out_);
    if (mode_ == CsvWriteMode::kAtomic && !committed_) std::remove(tmp_path_.c_str());
  }
}

void CsvWriter::row(const std::vector<std::string>& fields) {
  if (fields.size() != width_) throw std::logic_error("CsvWriter::row: wrong number of fields");
  write_line(fields);
  flush_stream();
}

void CsvWriter::write_line(const std::vector<std::string>& fields) {
  for (size_t i = 0; i < fields.size(); ++i) {
    const std::string& f = fields[i];
    if (i) std::fputc(',', out_);
    if (f.find_first_of(",\"\n") != std::string::npos) {
      std::fputc('"', out_);
      for (char c : f) {
        if (c == '"') std::fputc('"', out_);
        std::fputc(c, out_);
      }
      std::fputc('"', out_);
    } else {
      std::fputs(f.c_str(), out_);
    }
  }
  std::fputc('\n', out_);
}

void CsvWriter::flush_stream() {
  if (mode_ == CsvWriteMode::kStream && std::fflush(out_) != 0 && stream_errno_ == 0)
    stream_errno_ = errno;
}

void CsvWriter::commit() {
  if (out_ == stdout || mode_ == CsvWriteMode::kStream) {
    if (std::fflush(out_) != 0 && stream_errno_ == 0) stream_errno_ = errno;
    committed_ = true;
    if (stream_errno_ != 0)
      throw InputError(path_ + ": cannot write: " + std::strerror(stream_errno_));
    return;
  }
  bool ok = std::fflush(out_) == 0;
  ok = (::fsync(::fileno(out_)) == 0) && ok;
  ok = (std::fclose(out_) == 0) && ok;
  out_ = nullptr;
  if (!ok || std::rename(tmp_path_.c_str(), path_.c_str()) != 0) {
    std::remove(tmp_path_.c_str());
    throw InputError(path_ + ": cannot write: " + std::strerror(errno));
  }
  committed_ = true;
}

}  // namespace plumb::io
