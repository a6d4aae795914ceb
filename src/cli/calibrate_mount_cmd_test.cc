// plumb calibrate --mount and plumb apply's covered column, end to end through the built binary
// (the fit itself is tested against the simulator's truth in src/selfcal/selfcal_test.cc).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "cli/test_support.h"
#include "core/units.h"
#include "io/csv.h"

namespace {

namespace fs = std::filesystem;
using plumb::cli::test::run_plumb;

fs::path scratch(const std::string& name) {
  return plumb::cli::test::scratch("calibrate_mount", name);
}

void write_sphere(const fs::path& path, int n) {
  std::ofstream f(path);
  f.precision(17);
  f << "x,y,z,temp\n";
  const double golden = plumb::units::kPi * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - (2 * i + 1.0) / n, r = std::sqrt(1 - z * z), ph = golden * i;
    f << 1.006 * r * std::cos(ph) + 0.02 << "," << 0.996 * r * std::sin(ph) - 0.018 << ","
      << 0.993 * z << ",21.5\n";
  }
}

std::string read(const fs::path& p) {
  std::ifstream f(p);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

TEST(CalibrateMountCmd, ApplyFlagsReadingsOutsideTheCoveredRegion) {
  const fs::path d = scratch("covered");
  write_sphere(d / "s.csv", 300);
  std::string out;
  ASSERT_EQ(run_plumb("calibrate --sphere " + (d / "s.csv").string() + " --n-inter 0 --out " +
                          (d / "cal.json").string(),
                      &out),
            0)
      << out;
  // A rig calibration has no region: no column.
  ASSERT_EQ(run_plumb("apply --cal " + (d / "cal.json").string() + " --in " +
                          (d / "s.csv").string() + " --out " + (d / "a.csv").string(),
                      &out),
            0)
      << out;
  EXPECT_FALSE(plumb::io::read_csv((d / "a.csv").string()).find("covered"));
  // The same calibration, covered only where the pre-scaled x is within ±0.5.
  std::string cal = read(d / "cal.json");
  cal.insert(cal.find('{') + 1,
             "\"covered\": {\"table_input\": [[-0.5, 0.5], [-2, 2], [-2, 2]], \"bands\": []},");
  std::ofstream(d / "band.json") << cal;
  ASSERT_EQ(run_plumb("apply --cal " + (d / "band.json").string() + " --in " +
                          (d / "s.csv").string() + " --out " + (d / "b.csv").string(),
                      &out),
            0)
      << out;
  EXPECT_NE(out.find("outside the region"), std::string::npos) << out;
  const plumb::io::CsvTable t = plumb::io::read_csv((d / "b.csv").string());
  const plumb::io::CsvTable in = plumb::io::read_csv((d / "s.csv").string());
  ASSERT_TRUE(t.find("covered"));
  int outside = 0;
  for (size_t r = 0; r < t.rows(); ++r) {
    // The pre-scale is about the identity here (offsets of 0.02 g): well inside or outside.
    const double x = in.number(r, 0);
    if (std::abs(std::abs(x) - 0.5) < 0.1) continue;
    EXPECT_EQ(t.text(r, *t.find("covered")), std::abs(x) < 0.5 ? "1" : "0") << r << " x " << x;
    outside += t.text(r, *t.find("covered")) == "0";
  }
  EXPECT_GT(outside, 50);
  // Applying twice is refused.
  EXPECT_NE(run_plumb("apply --cal " + (d / "band.json").string() + " --in " +
                          (d / "b.csv").string() + " --out " + (d / "c.csv").string(),
                      &out),
            0);
  EXPECT_NE(out.find("already has a '"), std::string::npos) << out;
}

TEST(CalibrateMountCmd, RefusesInputThatIsNotOneMountCampaign) {
  const fs::path d = scratch("refuse");
  write_sphere(d / "s.csv", 40);
  std::string out;
  EXPECT_NE(
      run_plumb("calibrate --mount " + (d / "m").string() + " --out " + (d / "o").string(), &out),
      0);
  EXPECT_NE(out.find("needs --sensors TUBE,HOUR"), std::string::npos) << out;
  EXPECT_NE(run_plumb("calibrate --mount " + (d / "s.csv").string() + " " + (d / "s.csv").string() +
                          " --out " + (d / "o").string(),
                      &out),
            0);
  EXPECT_NE(out.find("s.csv: not a mount campaign file"), std::string::npos) << out;
  EXPECT_NE(
      run_plumb("calibrate --mount " + (d / "s.csv").string() + " " + (d / "s.csv").string(), &out),
      0);
  EXPECT_NE(out.find("give it with --out DIR"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(d / "o"));
}

}  // namespace
