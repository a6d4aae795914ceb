// plumb selfcal solve: positions from raw readings of both sensors with the outputs of
// `plumb calibrate --mount` (selfcal/selfcal.h, SelfCalSolver; docs/formats.md,
// "Self-calibration outputs").
#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "cli/command.h"
#include "core/units.h"
#include "io/csv.h"
#include "mount/model.h"
#include "mount/solve.h"
#include "selfcal/hour_model.h"
#include "selfcal/selfcal.h"
#include "sensor/calibration.h"

namespace plumb::cli {
// A named namespace of its own, not an anonymous one: the command is a unity build.
namespace selfcal_cmd {

using plumb::units::kArcsec;
using plumb::units::kDeg;

struct Options {
  std::string dir;
  std::string in;
  std::string out;
};

std::string read_in_dir(const std::string& dir, const std::string& name) {
  return io::read_text_file(dir + "/" + name);
}

int run(const Options& o) {
  const std::string manifest_path = o.dir + "/selfcal.json";
  nlohmann::json m;
  try {
    m = nlohmann::json::parse(io::read_text_file(manifest_path));
  } catch (const nlohmann::json::exception& e) {
    throw io::InputError(manifest_path + ": not JSON (" + e.what() + ")");
  }
  if (!m.is_object() || m.value("format", "") != "plumb-selfcal" || m.value("version", 0) != 1 ||
      !m.contains("systematic_g") || !m["systematic_g"].is_number())
    throw io::InputError(manifest_path +
                         ": not a version-1 self-calibration manifest (plumb calibrate --mount "
                         "--out DIR writes one)");
  auto cal = sensor::parse_calibration_json(read_in_dir(o.dir, m.value("tube", "tube.json")));
  if (!cal.ok()) throw io::InputError(o.dir + "/tube.json: " + cal.status().message());
  auto hour = selfcal::parse_hour_model_json(read_in_dir(o.dir, m.value("hour", "hour.json")));
  if (!hour.ok()) throw io::InputError(o.dir + "/hour.json: " + hour.status().message());
  auto model = mount::parse_model_json(read_in_dir(o.dir, m.value("model", "model.json")));
  if (!model.ok()) throw io::InputError(o.dir + "/model.json: " + model.status().message());
  const selfcal::SelfCalSolver solver(cal.value(), model.value(), hour.value(),
                                      m["systematic_g"].get<double>());

  const io::CsvTable t = io::read_csv(o.in);
  const size_t cx = t.require("x"), cy = t.require("y"), cz = t.require("z");
  const size_t hx = t.require("hx"), hy = t.require("hy"), hz = t.require("hz");
  const auto ct = t.find("temp");
  const auto sx = t.find("sx"), sy = t.find("sy"), sz = t.find("sz"), cn = t.find("n");
  const auto hsx = t.find("hsx"), hsy = t.find("hsy"), hsz = t.find("hsz"), hn = t.find("hn");
  const std::vector<std::string> added = {"ha_deg", "dec_deg", "alt_deg",     "sigma_arcsec",
                                          "flag",   "covered", "hour_ha_deg", "hour_sigma_arcsec"};
  for (const std::string& c : added)
    if (t.find(c))
      throw io::InputError(o.in + ": already has a '" + c +
                           "' column (an output of plumb selfcal solve?); give raw readings");
  auto sem = [&](size_t r, std::optional<size_t> a, std::optional<size_t> b,
                 std::optional<size_t> c, std::optional<size_t> n) {
    if (!(a && b && c)) return 0.0;
    const Eigen::RowVector3d s(t.number(r, *a), t.number(r, *b), t.number(r, *c));
    if (s.minCoeff() < 0) throw io::InputError(t.where(r) + ": a spread is negative");
    const double count = n ? t.number(r, *n) : 1.0;
    if (!(count >= 1)) throw io::InputError(t.where(r) + ": a sample count below 1");
    return std::sqrt(s.squaredNorm() / 3 / count);
  };
  std::vector<std::string> columns = t.columns();
  columns.insert(columns.end(), added.begin(), added.end());
  std::vector<std::vector<std::string>> rows;
  int uncovered = 0;
  for (size_t r = 0; r < t.rows(); ++r) {
    const Eigen::RowVector3d tube(t.number(r, cx), t.number(r, cy), t.number(r, cz));
    const Eigen::RowVector3d hraw(t.number(r, hx), t.number(r, hy), t.number(r, hz));
    const double temp = ct ? t.number(r, *ct) : cal->t0_c();
    const selfcal::SelfCalSolution s =
        solver.solve(tube, temp, sem(r, sx, sy, sz, cn), hraw, sem(r, hsx, hsy, hsz, hn));
    uncovered += !s.covered;
    std::vector<std::string> f;
    for (size_t c = 0; c < t.columns().size(); ++c) f.push_back(t.text(r, c));
    f.push_back(io::format_number(s.solution.ha_rad / kDeg, 10));
    f.push_back(io::format_number(s.solution.dec_rad / kDeg, 10));
    f.push_back(io::format_number(s.solution.alt_rad / kDeg, 10));
    f.push_back(io::format_number(s.solution.sigma_rad / kArcsec, 4));
    f.push_back(mount::flag_name(s.solution.flag));
    f.push_back(s.covered ? "1" : "0");
    f.push_back(io::format_number(s.hour.tau_rad / kDeg, 10));
    f.push_back(io::format_number(s.hour.sigma_rad / kArcsec, 4));
    rows.push_back(std::move(f));
  }
  io::CsvWriter w(o.out, columns, {"positions by plumb selfcal solve --dir " + o.dir});
  for (const auto& f : rows) w.row(f);
  w.commit();
  if (uncovered)
    std::fprintf(stderr,
                 "plumb selfcal solve: warning: %d of %zu tube readings lie outside the "
                 "calibrated region (covered = 0)\n",
                 uncovered, rows.size());
  if (o.out != "-") std::fprintf(stderr, "wrote %zu rows to %s\n", rows.size(), o.out.c_str());
  return 0;
}

const bool registered = register_command(
    "selfcal", "use a self-calibration (plumb calibrate --mount)", [](CLI::App& app) {
      auto o = std::make_shared<Options>();
      app.require_subcommand(1);
      CLI::App* solve = app.add_subcommand(
          "solve", "hour angle and declination from raw readings of both sensors");
      solve->add_option("--dir", o->dir, "the directory plumb calibrate --mount --out wrote")
          ->required()
          ->check(CLI::ExistingDirectory);
      solve
          ->add_option("--in", o->in,
                       "CSV: x,y,z raw tube reading (optional sx,sy,sz,n,temp) and hx,hy,hz "
                       "raw hour-axis reading (optional hsx,hsy,hsz,hn)")
          ->required();
      solve->add_option("--out", o->out, "output CSV ('-' for standard output)")->required();
      return [o] { return run(*o); };
    });

}  // namespace selfcal_cmd
}  // namespace plumb::cli
