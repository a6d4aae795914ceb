// plumb calibrate: fit a calibration to sphere, circle and stream recordings (docs/calibration.md).
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "cli/calibrate_mount_cmd.h"
#include "cli/command.h"
#include "core/units.h"
#include "io/csv.h"
#include "sensor/calibration.h"
#include "sensor/fit.h"
#include "sensor/static_intervals.h"

namespace plumb::cli {
// A named namespace of its own, not an anonymous one: the command is a unity build
// (src/cli/CMakeLists.txt), in which the files' local names must not meet.
namespace calibrate_cmd {

using plumb::units::kArcsec;
using plumb::units::kDeg;

struct Options {
  std::vector<std::string> sphere;
  std::string circles;
  std::string stream;
  std::string out = "cal.json";
  int n_inter = -1;
  int max_n_inter = sensor::FitOptions{}.max_n_inter;
  double smoothness = -1;
  std::string order = "before";
  bool sequential = false;
  double moving_sigma = sensor::FitOptions{}.moving_sigma;
  double site_lat_deg = NAN;
  double site_height_m = NAN;
  std::string sensor;
  std::vector<std::string> mount;  // --mount: the self-calibration (calibrate_mount_cmd.cc)
  std::vector<int> mount_sensors;
  std::string refs;
};

// The part the inputs come from (docs/formats.md, "The sensor type"): the first file that names
// one; every other that names one must agree.
struct DeclaredSensor {
  sensor::SensorType type = sensor::SensorType::kUnknown;
  std::string source;  // the file, or "--sensor"

  void add(sensor::SensorType t, const std::string& from) {
    if (t == sensor::SensorType::kUnknown) return;
    if (type == sensor::SensorType::kUnknown) {
      type = t;
      source = from;
    } else if (t != type) {
      throw CommandError(from + " says its readings come from an " + sensor::sensor_type_name(t) +
                         " but " + source + " says an " + sensor::sensor_type_name(type) +
                         "; calibrate one sensor at a time (or correct the '# sensor:' line)");
    }
  }
};

// The file's text and the sensor its "# sensor:" line declares.
std::string read_declaring(const std::string& path, DeclaredSensor* declared) {
  std::string text = io::read_text_file(path);
  Result<sensor::SensorType> t = sensor::readings_sensor_type(text);
  if (!t.ok()) {
    // "line N: ..." becomes "path:N: ...", as every other input error names its place.
    const std::string& m = t.status().message();
    throw io::InputError(path + ":" + (m.rfind("line ", 0) == 0 ? m.substr(5) : " " + m));
  }
  declared->add(t.value(), path);
  return text;
}

// Reads bin-mean readings: x,y,z required; sx,sy,sz (all three), n, temp and run optional.
std::vector<sensor::Reading> read_readings(const std::string& path, bool circles,
                                           DeclaredSensor* declared) {
  io::CsvTable t = io::CsvTable::parse(read_declaring(path, declared), path);
  size_t cx = t.require("x"), cy = t.require("y"), cz = t.require("z");
  auto sx = t.find("sx"), sy = t.find("sy"), sz = t.find("sz"), cn = t.find("n"),
       ct = t.find("temp");
  std::optional<size_t> cr;
  if (circles) cr = t.require("run");
  if ((sx || sy || sz) && !(sx && sy && sz))
    throw io::InputError(path +
                         ": has some of the columns sx, sy, sz but not all three; give "
                         "all three spreads or none");
  std::vector<sensor::Reading> out;
  for (size_t r = 0; r < t.rows(); ++r) {
    sensor::Reading g;
    g.raw = {t.number(r, cx), t.number(r, cy), t.number(r, cz)};
    if (sx) {
      Eigen::RowVector3d s(t.number(r, *sx), t.number(r, *sy), t.number(r, *sz));
      if (s.minCoeff() < 0)
        throw io::InputError(t.where(r) + ": a spread (sx, sy, sz) is negative");
      double n = 1;
      if (cn) {
        n = t.number(r, *cn);
        if (!(n >= 1) || n != std::floor(n) || n > 1e9)
          throw io::InputError(t.where(r) + ": column 'n' must be a whole number, at least 1");
      }
      g = sensor::bin_reading(g.raw, s, static_cast<int>(n));
      if (!cn) g.samples = 0;  // unknown: the moving cut uses the spread alone
    }
    if (ct) g.temp_c = t.number(r, *ct);
    if (cr) {
      double run = t.number(r, *cr);
      if (run != std::floor(run))
        throw io::InputError(t.where(r) + ": column 'run' must be a whole number");
      g.run = static_cast<int>(run);
    }
    out.push_back(g);
  }
  if (out.empty()) throw io::InputError(path + ": no data rows");
  return out;
}

std::vector<sensor::Reading> read_stream(const std::string& path, size_t* intervals,
                                         DeclaredSensor* declared) {
  io::CsvTable t = io::CsvTable::parse(read_declaring(path, declared), path);
  size_t ct = t.require("t"), cx = t.require("x"), cy = t.require("y"), cz = t.require("z");
  auto ctemp = t.find("temp");
  sensor::Stream s;
  for (size_t r = 0; r < t.rows(); ++r) {
    double time = t.number(r, ct);
    if (r > 0 && !(time > s.t_s.back()))
      throw io::InputError(t.where(r) + ": column 't' does not increase; sort the stream by time");
    s.t_s.push_back(time);
    s.raw.push_back({t.number(r, cx), t.number(r, cy), t.number(r, cz)});
    if (ctemp) s.temp_c.push_back(t.number(r, *ctemp));
  }
  auto iv = sensor::find_static_intervals(s, {});
  if (!iv.ok()) throw io::InputError(path + ": " + iv.status().message());
  std::vector<sensor::Reading> out;
  for (const auto& i : iv.value()) out.push_back(i.reading);
  *intervals = out.size();
  return out;
}

int run(const Options& o) {
  if (!o.mount.empty()) {
    if (!o.sphere.empty() || !o.stream.empty() || !o.circles.empty())
      throw CommandError(
          "--mount calibrates from a mount campaign alone; leave out --sphere, "
          "--circles and --stream");
    if (o.out == "cal.json")
      throw CommandError("--mount writes a directory of files; give it with --out DIR");
    return calibrate_mount::run({o.mount, o.mount_sensors, o.refs, o.out});
  }
  if (!o.refs.empty() || !o.mount_sensors.empty())
    throw CommandError("--refs and --sensors go with --mount");
  if (o.sphere.empty() && o.stream.empty())
    throw CommandError("give at least one --sphere FILE or a --stream FILE");
  sensor::FitInput in;
  std::string sources;
  DeclaredSensor declared;
  if (!o.sensor.empty()) {
    const std::optional<sensor::SensorType> t = sensor::parse_sensor_type(o.sensor);
    if (!t)
      throw CommandError("--sensor must be mma8453q, mma8451q, adxl355 or unknown, got '" +
                         o.sensor + "'");
    declared.add(*t, "--sensor");
  }
  for (const auto& f : o.sphere) {
    auto r = read_readings(f, false, &declared);
    in.sphere.insert(in.sphere.end(), r.begin(), r.end());
    std::printf("read %zu sphere readings from %s\n", r.size(), f.c_str());
    sources += (sources.empty() ? "" : ", ") + f;
  }
  if (!o.stream.empty()) {
    size_t n = 0;
    auto r = read_stream(o.stream, &n, &declared);
    in.sphere.insert(in.sphere.end(), r.begin(), r.end());
    std::printf("found %zu static intervals in %s\n", n, o.stream.c_str());
    sources += (sources.empty() ? "" : ", ") + o.stream;
  }
  if (!o.circles.empty()) {
    in.circles = read_readings(o.circles, true, &declared);
    std::printf("read %zu circle readings from %s\n", in.circles.size(), o.circles.c_str());
    sources += ", " + o.circles;
  }
  if (std::isnan(o.site_lat_deg) != std::isnan(o.site_height_m))
    throw CommandError("give both --site-lat-deg and --site-height-m, or neither");
  if (!std::isnan(o.site_lat_deg)) {
    if (std::abs(o.site_lat_deg) > 90) throw CommandError("--site-lat-deg must be within ±90");
    in.site = sensor::Site{o.site_lat_deg * kDeg, o.site_height_m};
  }
  sensor::FitOptions fo;
  fo.n_inter = o.n_inter;
  if (o.max_n_inter < 1) throw CommandError("--max-n-inter must be at least 1");
  fo.max_n_inter = o.max_n_inter;
  if (!(o.smoothness == -1 || o.smoothness > 0))
    throw CommandError(
        "--smoothness must be positive, or -1 to choose it by maximum marginal likelihood");
  fo.smoothness = o.smoothness;
  fo.sequential = o.sequential;
  if (!(o.moving_sigma >= 0)) throw CommandError("--moving-sigma must be 0 (no cut) or positive");
  fo.moving_sigma = o.moving_sigma;
  if (o.order == "auto")
    fo.order = sensor::FitOptions::Order::kAuto;
  else if (o.order == "after")
    fo.order = sensor::FitOptions::Order::kAfterAffine;
  else if (o.order == "before")
    fo.order = sensor::FitOptions::Order::kBeforeAffine;
  else
    throw CommandError("--order must be before, after or auto");
  auto r = sensor::fit_calibration(in, fo);
  if (!r.ok()) throw CommandError("cannot calibrate from " + sources + ": " + r.status().message());
  r->calibration.sensor = declared.type;
  const sensor::Calibration& cal = r->calibration;
  const sensor::FitStats& st = cal.stats;
  if (declared.type != sensor::SensorType::kUnknown)
    std::printf("sensor: %s (from %s)\n", sensor::sensor_type_name(declared.type),
                declared.source.c_str());
  else
    std::printf(
        "sensor: unknown (no input has a '# sensor:' line; --sensor NAME records the part, so "
        "that plumb apply can check it)\n");
  std::printf(
      "points: %d total, %d used (%d on circles), %d outliers rejected, %d rejected as "
      "moving\n",
      st.points_total, st.points_used, st.circle_points_used, st.points_rejected_outlier,
      st.points_rejected_moving);
  for (const auto& m : r->messages) std::printf("note: %s\n", m.c_str());
  std::printf("model: N_inter %d (%s), thermal %s, %d parameters\n", cal.n_inter(),
              cal.n_inter() ? sensor::table_order_name(cal.order()) : "no tables",
              cal.thermal() ? "linear in T" : "no", cal.parameter_count());
  std::printf("model selection: %s\n", st.selection.c_str());
  for (const auto& c : st.validation)
    std::printf("  held-out check N_inter=%d smoothness %.3g: chi2/row %.4g, RMS |a|-1 %.3e g\n",
                c.n_inter, c.smoothness, c.heldout_chi2, c.heldout_rms_g);
  std::printf("residual RMS of |a| - 1 by stage:\n");
  for (const auto& g : st.stages)
    std::printf("  %-44s %.3e g  %8.1f arcsec\n", g.name.c_str(), g.rms_g, g.rms_g / kArcsec);
  if (st.planar_rms_g > 0) std::printf("planar residual RMS: %.3e g\n", st.planar_rms_g);
  if (st.noise_floor_g > 0)
    std::printf("noise floor: %.3e g (%.1f arcsec); residual / noise floor = %.3f\n",
                st.noise_floor_g, st.noise_floor_g / kArcsec, st.residual_rms_g / st.noise_floor_g);
  else
    std::printf("noise floor: unknown (no sx, sy, sz columns)\n");
  std::printf("noise model: declared noise x %.3g, model error %.3e g per axis\n", st.noise_scale,
              st.model_sigma_g);
  std::printf("diagnosis: %s\n", st.diagnosis.c_str());
  std::printf("predicted calibration error of a direction: %.1f arcsec RMS, %.1f max (1 sigma)\n",
              st.predicted_angle_rms_rad / kArcsec, st.predicted_angle_max_rad / kArcsec);
  io::write_file_atomic(o.out, sensor::calibration_to_json(cal));
  std::printf("wrote %s\n", o.out.c_str());
  return 0;
}

const bool registered = register_command(
    "calibrate", "fit an accelerometer calibration (sphere, circles, stream recordings)",
    [](CLI::App& app) {
      auto o = std::make_shared<Options>();
      app.add_option("--sphere", o->sphere,
                     "sphere CSV (x,y,z; optional sx,sy,sz,n,temp); repeat for more files")
          ->check(CLI::ExistingFile);
      app.add_option("--circles", o->circles, "single-axis runs CSV (the same plus run)")
          ->check(CLI::ExistingFile);
      app.add_option("--stream", o->stream, "raw time series CSV (t,x,y,z; optional temp)")
          ->check(CLI::ExistingFile);
      app.add_option("--out", o->out, "calibration file to write")->capture_default_str();
      app.add_option("--n-inter", o->n_inter,
                     "table resolution N_inter (2·N_inter intervals); -1 chooses by held-out "
                     "validation, 0 is affine only")
          ->capture_default_str();
      app.add_option("--max-n-inter", o->max_n_inter,
                     "the finest grid the automatic choice tries (the fit's time grows as "
                     "N_inter^3: about 1 s per step at 400, 8 s at 800)")
          ->capture_default_str();
      app.add_option("--smoothness", o->smoothness,
                     "roughness of the tables, scale-free (docs/calibration.md, \"Model "
                     "selection\"); -1 chooses it by maximum marginal likelihood (REML)")
          ->capture_default_str();
      app.add_option("--order", o->order,
                     "tables before the affine step (on each raw channel), after it (the "
                     "paper's order), or auto (held-out validation)")
          ->capture_default_str();
      app.add_flag("--sequential", o->sequential,
                   "the paper's sequential procedure instead of the joint fit");
      app.add_option("--moving-sigma", o->moving_sigma,
                     "reject a bin as moving when its spread (sx,sy,sz) exceeds a static bin's "
                     "by this many standard deviations of a static bin's scatter; 0: no cut")
          ->capture_default_str();
      app.add_option("--site-lat-deg", o->site_lat_deg, "calibration site latitude, degrees");
      app.add_option("--site-height-m", o->site_height_m, "calibration site height, metres");
      app.add_option("--sensor", o->sensor,
                     "the part the readings come from (mma8453q, mma8451q, adxl355) when their "
                     "files have no '# sensor:' line; recorded in the calibration");
      app.add_option("--mount", o->mount,
                     "self-calibration: a mount campaign's file prefix (plumb campaign mount "
                     "--out FILE) or its two files, tube sensor first; --out is then a "
                     "directory (docs/calibration.md, \"Self-calibration on the mount\")")
          ->expected(1, 2);
      app.add_option("--sensors", o->mount_sensors,
                     "with --mount and a prefix: the tube and hour-axis sensor nodes, TUBE,HOUR")
          ->delimiter(',')
          ->expected(2);
      app.add_option("--refs", o->refs,
                     "with --mount: plate-solved references (plumb pointing refs), one per "
                     "plate-solve pose of the campaign in order, or with a 'point' column")
          ->check(CLI::ExistingFile);
      return [o] { return run(*o); };
    });

}  // namespace calibrate_cmd
}  // namespace plumb::cli
