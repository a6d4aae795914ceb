#include "io/csv.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>

namespace plumb::io {
namespace {

std::string error_of(std::string_view text) {
  try {
    CsvTable t = CsvTable::parse(text, "in.csv");
    for (size_t r = 0; r < t.rows(); ++r)
      for (size_t c = 0; c < t.columns().size(); ++c) t.number(r, c);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Csv, ParsesHeaderCommentsAndBlankLines) {
  CsvTable t = CsvTable::parse("# made by hand\n\nx, y ,z\n1,2,3\n# mid\n4,5,6\n", "a.csv");
  ASSERT_EQ(t.rows(), 2u);
  EXPECT_EQ(t.columns(), (std::vector<std::string>{"x", "y", "z"}));
  EXPECT_EQ(t.line(0), 4);
  EXPECT_EQ(t.line(1), 6);
  EXPECT_DOUBLE_EQ(t.number(1, t.require("y")), 5.0);
}

TEST(Csv, HandlesCrLfAndQuotes) {
  CsvTable t = CsvTable::parse("a,b\r\n\"x,\"\"y\"\"\",2\r\n", "q.csv");
  ASSERT_EQ(t.rows(), 1u);
  EXPECT_EQ(t.text(0, 0), "x,\"y\"");
  EXPECT_DOUBLE_EQ(t.number(0, 1), 2.0);
}

TEST(Csv, ErrorsNameFileLineAndColumn) {
  EXPECT_EQ(error_of("x,y\n1,2\n1,abc\n"), "in.csv:3: column 'y': 'abc' is not a number");
  EXPECT_EQ(error_of("x,y\n1,nan\n"),
            "in.csv:2: column 'y': 'nan' is not a finite number; fix or remove the row");
  EXPECT_EQ(error_of("x,y\n1,2,3\n"), "in.csv:2: 3 fields, but the header has 2 (x,y)");
  EXPECT_EQ(error_of("x,y\n1,\n"), "in.csv:2: column 'y': empty field where a number is expected");
  EXPECT_EQ(error_of("# only\n"), "in.csv: no header row (the file is empty or all comments)");
  EXPECT_EQ(error_of("x,x\n"), "in.csv:1: header names column 'x' twice");
}

TEST(Csv, RequireNamesTheHeader) {
  CsvTable t = CsvTable::parse("x,y\n", "p.csv");
  try {
    t.require("z");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "p.csv: no column 'z' (the header has: x,y)");
  }
}

// The library forms return the messages the throwing forms throw, as statuses, and never throw.
TEST(Csv, TryFormsReturnStatusesWithTheSameMessages) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("plumb-csv-try-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string good = (dir / "good.csv").string(), bad = (dir / "bad.csv").string();
  ASSERT_TRUE(try_write_file_atomic(good, "x,y\n1,2\n").ok());
  ASSERT_TRUE(try_write_file_atomic(bad, "x,y\n1,2,3\n").ok());
  Result<CsvTable> t = try_read_csv(good);
  ASSERT_TRUE(t.ok()) << t.status().message();
  EXPECT_DOUBLE_EQ(t.value().number(0, t.value().require("y")), 2.0);

  Result<CsvTable> malformed = try_read_csv(bad);
  ASSERT_FALSE(malformed.ok());
  EXPECT_EQ(malformed.status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(malformed.status().message(), bad + ":2: 3 fields, but the header has 2 (x,y)");

  const std::string missing = (dir / "missing.csv").string();
  Result<CsvTable> absent = try_read_csv(missing);
  ASSERT_FALSE(absent.ok());
  EXPECT_EQ(absent.status().code(), StatusCode::kUnavailable);
  try {
    read_csv(missing);
    FAIL() << "read_csv of a missing file did not throw";
  } catch (const InputError& e) {
    EXPECT_EQ(absent.status().message(), e.what());
  }

  // A directory that does not exist: nothing written, the path in the message.
  Status s = try_write_file_atomic((dir / "no" / "such.csv").string(), "x\n");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_NE(s.message().find("no/such.csv: cannot write"), std::string::npos) << s.message();
  std::filesystem::remove_all(dir);
}

TEST(Csv, WriterRoundTripAndNothingWithoutCommit) {
  auto dir = std::filesystem::temp_directory_path() / ("plumb_csv_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  std::string path = (dir / "out.csv").string();
  {
    CsvWriter w(path, {"name", "v"});
    w.row({"a,b", format_number(0.1)});
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  {
    CsvWriter w(path, {"name", "v"}, {"test"});
    w.row({"a,b", format_number(0.1)});
    w.row({"c", format_number(-1.0 / 3.0)});
    w.commit();
  }
  CsvTable t = read_csv(path);
  ASSERT_EQ(t.rows(), 2u);
  EXPECT_EQ(t.text(0, 0), "a,b");
  EXPECT_EQ(t.number(0, 1), 0.1);
  EXPECT_EQ(t.number(1, 1), -1.0 / 3.0);
  std::filesystem::remove_all(dir);
}

TEST(Csv, WriterPutsCommentsBeforeTheHeaderOnly) {
  auto dir = std::filesystem::temp_directory_path() / ("plumb_csvc_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "out.csv").string();
  {
    CsvWriter w(path, {"a", "b"}, {"made by a test", "two\nlines"});
    w.row({"1", "2"});
    w.commit();
  }
  EXPECT_EQ(read_text_file(path), "# made by a test\n# two\n# lines\na,b\n1,2\n");
  std::filesystem::remove_all(dir);
}

// kStream: the header and each row are in the file as soon as they are written (a killed
// writer keeps them; the CLI test kills plumb sim to show it), and commit() only flushes.
TEST(Csv, StreamWriterHasEveryRowOnDiskBeforeCommit) {
  auto dir = std::filesystem::temp_directory_path() / ("plumb_csvs_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "out.csv").string();
  std::ofstream(path) << "old content\n";
  {
    CsvWriter w(path, {"a", "b"}, {"streamed"}, CsvWriteMode::kStream);
    EXPECT_EQ(read_text_file(path), "# streamed\na,b\n");
    w.row({"1", "2"});
    EXPECT_EQ(read_text_file(path), "# streamed\na,b\n1,2\n");
    w.row({"3", "4"});
    EXPECT_EQ(read_csv(path).rows(), 2u);
  }  // no commit: what was written stays
  EXPECT_EQ(read_text_file(path), "# streamed\na,b\n1,2\n3,4\n");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir),
                          std::filesystem::directory_iterator()),
            1)
      << "no temporary file";
  std::filesystem::remove_all(dir);
}

TEST(Csv, FormatNumberRoundTrips) {
  for (double v : {0.0, 1.0, -2.5e-7, 1.0 / 3.0, 6.02214076e23, 0.1 + 0.2})
    EXPECT_EQ(std::strtod(format_number(v).c_str(), nullptr), v);
  EXPECT_EQ(format_number(0.5), "0.5");
}

}  // namespace
}  // namespace plumb::io
