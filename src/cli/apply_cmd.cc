// plumb apply: calibrate the x,y,z columns of a CSV file row by row.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "core/units.h"
#include "io/csv.h"
#include "sensor/calibration.h"

namespace plumb::cli {
// A named namespace of its own, not an anonymous one: the command is a unity build
// (src/cli/CMakeLists.txt), in which the files' local names must not meet.
namespace apply_cmd {

using plumb::units::kArcsec;
using plumb::units::kDeg;

struct Options {
  std::string cal;
  std::string in;
  std::string out;
  double site_lat_deg = NAN;
  double site_height_m = NAN;
  bool allow_sensor_mismatch = false;
};

// The readings' part against the calibration's (docs/formats.md, "The sensor type"): a
// mismatch is refused unless allowed; a calibration that does not record its part (older
// files) is applied to anything, with a note. Returns the part the output's readings are from.
sensor::SensorType check_sensor(const Options& o, const sensor::Calibration& cal,
                                sensor::SensorType data) {
  using sensor::SensorType;
  const char* cal_name = sensor::sensor_type_name(cal.sensor);
  const char* data_name = sensor::sensor_type_name(data);
  if (!sensor::sensor_types_match(cal.sensor, data)) {
    if (!o.allow_sensor_mismatch)
      throw CommandError(o.cal + " is a calibration for an " + cal_name + ", but " + o.in +
                         " holds " + data_name +
                         " readings (its '# sensor:' line); calibrate that sensor with plumb "
                         "calibrate, or pass --allow-sensor-mismatch to apply this one anyway");
    std::fprintf(stderr,
                 "plumb apply: warning: applying an %s calibration to %s readings "
                 "(--allow-sensor-mismatch)\n",
                 cal_name, data_name);
  }
  if (cal.sensor == SensorType::kUnknown)
    std::fprintf(stderr,
                 "plumb apply: note: %s does not record which sensor it calibrates (a file "
                 "from before plumb recorded it, or from readings without a '# sensor:' line); "
                 "it is applied to any readings\n",
                 o.cal.c_str());
  return data != SensorType::kUnknown ? data : cal.sensor;
}

int run(const Options& o) {
  auto parsed = sensor::parse_calibration_json(io::read_text_file(o.cal));
  if (!parsed.ok()) throw io::InputError(o.cal + ": " + parsed.status().message());
  sensor::Calibration cal = std::move(parsed).value();
  if (std::isnan(o.site_lat_deg) != std::isnan(o.site_height_m))
    throw CommandError("give both --site-lat-deg and --site-height-m, or neither");
  if (!std::isnan(o.site_lat_deg)) {
    auto moved = cal.relocated({o.site_lat_deg * kDeg, o.site_height_m});
    if (!moved.ok()) throw CommandError(o.cal + ": " + moved.status().message());
    cal = std::move(moved).value();
  }
  const std::string text = io::read_text_file(o.in);
  Result<sensor::SensorType> data_sensor = sensor::readings_sensor_type(text);
  if (!data_sensor.ok()) {
    const std::string& m = data_sensor.status().message();  // "line N: ..."
    throw io::InputError(o.in + ":" + (m.rfind("line ", 0) == 0 ? m.substr(5) : " " + m));
  }
  const sensor::SensorType out_sensor = check_sensor(o, cal, data_sensor.value());
  io::CsvTable t = io::CsvTable::parse(text, o.in);
  size_t cx = t.require("x"), cy = t.require("y"), cz = t.require("z");
  auto ct = t.find("temp");
  auto csx = t.find("sx"), csy = t.find("sy"), csz = t.find("sz"), cn = t.find("n");
  const bool with_noise = csx && csy && csz;
  // Per-reading 1σ direction errors (docs/formats.md): the calibration's own, and with the
  // reading's noise when the input has its spreads.
  const bool with_sigma = cal.covariance.size() > 0;
  if (!with_sigma)
    std::fprintf(stderr,
                 "plumb apply: note: %s has no parameter correlations (a version-1 file); no "
                 "per-reading error columns; recalibrate to get them\n",
                 o.cal.c_str());
  for (const char* name : {"cal_sigma_arcsec", "sigma_arcsec"})
    if (with_sigma && t.find(name))
      throw io::InputError(o.in + ": already has a '" + name +
                           "' column (an output of plumb apply?); apply the calibration to raw "
                           "readings");
  // A calibration that records its covered region (a self-calibration on the mount) flags
  // every reading outside it: its tables are held at the edge there, not extrapolated.
  const bool with_covered = cal.covered().has_value();
  if (with_covered && t.find("covered"))
    throw io::InputError(o.in +
                         ": already has a 'covered' column (an output of plumb apply?); "
                         "apply the calibration to raw readings");
  std::vector<std::string> columns = t.columns();
  if (with_sigma) columns.push_back("cal_sigma_arcsec");
  if (with_sigma && with_noise) columns.push_back("sigma_arcsec");
  if (with_covered) columns.push_back("covered");
  size_t uncovered = 0;
  if (cal.thermal() && !ct)
    std::fprintf(stderr,
                 "plumb apply: warning: %s has no 'temp' column; the calibration's thermal term "
                 "is evaluated at its reference %.2f °C\n",
                 o.in.c_str(), cal.t0_c());
  // Every row is computed before anything is written: bad input leaves no output.
  std::vector<std::vector<std::string>> rows;
  rows.reserve(t.rows());
  for (size_t r = 0; r < t.rows(); ++r) {
    Eigen::RowVector3d raw(t.number(r, cx), t.number(r, cy), t.number(r, cz));
    double temp = ct ? t.number(r, *ct) : cal.t0_c();
    Eigen::RowVector3d a = cal.apply(raw, temp);
    std::vector<std::string> fields;
    for (size_t c = 0; c < t.columns().size(); ++c) {
      if (c == cx)
        fields.push_back(io::format_number(a(0)));
      else if (c == cy)
        fields.push_back(io::format_number(a(1)));
      else if (c == cz)
        fields.push_back(io::format_number(a(2)));
      else
        fields.push_back(t.text(r, c));
    }
    if (with_sigma) {
      const double cal_rad = cal.direction_sigma_rad(raw, temp);
      fields.push_back(io::format_number(cal_rad / kArcsec, 4));
      if (with_noise) {
        const double n = cn ? t.number(r, *cn) : 1.0;
        if (!(n >= 1)) throw io::InputError(t.where(r) + ": column 'n' must be at least 1");
        const Eigen::RowVector3d s(t.number(r, *csx), t.number(r, *csy), t.number(r, *csz));
        if (s.minCoeff() < 0)
          throw io::InputError(t.where(r) + ": a spread (sx, sy, sz) is negative");
        const double noise_rad = cal.reading_noise_rad(raw, temp, s / std::sqrt(n));
        fields.push_back(io::format_number(std::hypot(cal_rad, noise_rad) / kArcsec, 4));
      }
    }
    if (with_covered) {
      const bool in = cal.covers(raw, temp);
      if (!in) ++uncovered;
      fields.push_back(in ? "1" : "0");
    }
    rows.push_back(std::move(fields));
  }
  if (uncovered)
    std::fprintf(stderr,
                 "plumb apply: warning: %zu of %zu readings lie outside the region %s was "
                 "calibrated on (column covered = 0): its tables are held at their edges there, "
                 "so those readings are less accurate than the calibration's sigma says\n",
                 uncovered, rows.size(), o.cal.c_str());
  std::vector<std::string> comments = {"x,y,z calibrated with " + o.cal +
                                       " (units of local gravity)"};
  if (out_sensor != sensor::SensorType::kUnknown)
    comments.push_back(std::string("sensor: ") + sensor::sensor_type_name(out_sensor));
  io::CsvWriter w(o.out, columns, comments);
  for (const auto& f : rows) w.row(f);
  w.commit();
  if (o.out != "-") std::fprintf(stderr, "wrote %zu rows to %s\n", rows.size(), o.out.c_str());
  return 0;
}

const bool registered = register_command(
    "apply", "apply a calibration to the x,y,z columns of a CSV file", [](CLI::App& app) {
      auto o = std::make_shared<Options>();
      app.add_option("--cal", o->cal, "calibration file (plumb calibrate)")
          ->required()
          ->check(CLI::ExistingFile);
      app.add_option("--in", o->in, "input CSV with x,y,z (optional temp)")->required();
      app.add_option("--out", o->out, "output CSV ('-' for standard output)")->required();
      app.add_option("--site-lat-deg", o->site_lat_deg,
                     "latitude where the readings were taken, degrees (rescales gravity)");
      app.add_option("--site-height-m", o->site_height_m, "height there, metres");
      app.add_flag("--allow-sensor-mismatch", o->allow_sensor_mismatch,
                   "apply a calibration of one sensor type (its file's \"sensor\") to readings "
                   "of another (their '# sensor:' line)");
      return [o] { return run(*o); };
    });

}  // namespace apply_cmd
}  // namespace plumb::cli
