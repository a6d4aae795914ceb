// `plumb demo report --dir DIR`: the demo's last step (scripts/demo.sh, docs/demo.md). Reads
// what the earlier steps left in DIR (calibrations, held-out sphere points with truth, the
// pointing model, the slew session), measures everything against the simulator's truth,
// draws the paper's figures with gnuplot, and writes DIR/report.txt.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "campaign/evaluate.h"
#include "cli/command.h"
#include "core/units.h"
#include "io/csv.h"
#include "mount/horizon.h"
#include "mount/model.h"
#include "mount/rotation.h"
#include "mount/solve.h"
#include "plot/plot.h"
#include "sensor/calibration.h"
#include "sensor/fit.h"

namespace plumb::cli {
// A named namespace of its own, not an anonymous one: the command is a unity build
// (src/cli/CMakeLists.txt), in which the files' local names must not meet.
namespace demo_cmd {

using plumb::units::kArcsec;
using plumb::units::kDeg;
using plumb::units::kHourAngle;

struct Options {
  std::string dir = "demo-out";
  int tube = 11;
  int hour = 12;
  double limit_deg = 10;
  double hysteresis_deg = 0.5;
  double slew_deg_s = 3;
  double bin_s = 0.1;
  double lever_arm_m = 0.5;
  // Pass/fail thresholds for the end-to-end test (0 = not checked).
  double max_cal_g = 0;
  double max_cal_arcsec = 0;
  double max_pointing_arcsec = 0;
  // The slew session ran with the tube node's interlock as the motors' stop input (plumb sim
  // --interlock-stop): it stops above the limit, so the switch's check below the limit does
  // not apply (scripts/check_stop.sh checks the stop against the truth instead), and
  // horizon-slew.png draws the stop (read_interlock_stop).
  bool interlock_stop = false;
};

sensor::Calibration load_cal(const std::string& path) {
  auto c = sensor::parse_calibration_json(io::read_text_file(path));
  if (!c.ok()) throw io::InputError(path + ": " + c.status().message());
  return std::move(c).value();
}

Eigen::RowVector3d vec(const io::CsvTable& t, size_t row, const char* a, const char* b,
                       const char* c) {
  return {t.number(row, t.require(a)), t.number(row, t.require(b)), t.number(row, t.require(c))};
}

struct SphereData {
  std::vector<Eigen::RowVector3d> raw, truth;
  std::vector<double> temp;
  std::vector<double> sem;  // per-axis standard error of each bin mean, g
};

SphereData read_sphere(const std::string& path, bool with_truth) {
  const io::CsvTable t = io::read_csv(path);
  SphereData d;
  for (size_t r = 0; r < t.rows(); ++r) {
    d.raw.push_back(vec(t, r, "x", "y", "z"));
    d.temp.push_back(t.number(r, t.require("temp")));
    if (with_truth) d.truth.push_back(vec(t, r, "gx", "gy", "gz"));
    const Eigen::RowVector3d sd = vec(t, r, "sx", "sy", "sz");
    d.sem.push_back(sensor::bin_mean_sem(sd, static_cast<int>(t.number(r, t.require("n")))));
  }
  return d;
}

std::vector<sensor::Reading> readings(const std::string& path, bool circles) {
  const io::CsvTable t = io::read_csv(path);
  std::vector<sensor::Reading> out;
  const size_t n = t.require("n");
  for (size_t r = 0; r < t.rows(); ++r) {
    sensor::Reading s =
        sensor::bin_reading(vec(t, r, "x", "y", "z"), vec(t, r, "sx", "sy", "sz"),
                            static_cast<int>(t.number(r, n)), t.number(r, t.require("temp")));
    if (circles) s.run = static_cast<int>(t.number(r, t.require("run")));
    out.push_back(s);
  }
  return out;
}

// The interlock's stop in the slew session (--interlock-stop), for horizon-slew.png: the pin's
// first armed stop for "below the limit" and its next go from sim-scope.log, the trip altitude
// from interlock-show.log, and the tube node's true altitude at every bin end from
// truth-scope.csv. Those are on the simulator's bus clock; the session's clock (its first bin
// ends at one bin) is that clock from the session's start, found by matching each slew.csv
// row's true mid-bin pose (true_ha_deg, true_dec_deg) with the truth rows'.
// scripts/check_stop.sh checks the same stop against the same truth (step 8).
struct InterlockStop {
  double trip_deg = 0, margin_deg = 0;
  double stop_s = 0, go_s = 0;       // session time
  double stop_alt_deg = 0;           // true altitude when the pin stopped
  double cross_s = std::nan("");     // the true crossing of the trip altitude
  double rest_s = 0, rest_deg = 0;   // the lowest true altitude from stop to go
  std::vector<double> t_s, alt_deg;  // the tube's true altitude, bin ends
  std::vector<double> row_s;         // the session time of each slew.csv row's bin end
};

InterlockStop read_interlock_stop(const Options& o, const io::CsvTable& slew) {
  const std::string d = o.dir + "/";
  InterlockStop st;
  {
    const std::string path = d + "interlock-show.log";
    std::istringstream in(io::read_text_file(path));
    std::string line;
    bool found = false;
    while (std::getline(in, line)) {
      if (std::sscanf(line.c_str(), "trip altitude: %lf", &st.trip_deg) == 1) found = true;
    }
    if (!found) {
      throw io::InputError(path +
                           ": no 'trip altitude:' line; run plumb interlock show on the "
                           "tube node after plumb interlock set (scripts/demo.sh step 6)");
    }
    st.margin_deg = st.trip_deg - o.limit_deg;
  }
  const std::string truth_path = d + "truth-scope.csv";
  const io::CsvTable truth = io::read_csv(truth_path);
  double offset = 0;  // bus time of the session's start
  struct Row {
    double t_end, ha_mid, dec_mid, alt_start, alt_end;
  };
  std::vector<Row> rows;
  {
    const size_t c_node = truth.require("node"), c_t = truth.require("t_end_s");
    const size_t c_ha0 = truth.require("ha_start_deg"), c_ha1 = truth.require("ha_end_deg");
    const size_t c_de0 = truth.require("dec_start_deg"), c_de1 = truth.require("dec_end_deg");
    const size_t c_a0 = truth.require("alt_start_deg"), c_a1 = truth.require("alt_end_deg");
    for (size_t r = 0; r < truth.rows(); ++r) {
      if (truth.number(r, c_node) != o.tube || truth.text(r, c_a0).empty()) continue;
      rows.push_back({truth.number(r, c_t), 0.5 * (truth.number(r, c_ha0) + truth.number(r, c_ha1)),
                      0.5 * (truth.number(r, c_de0) + truth.number(r, c_de1)),
                      truth.number(r, c_a0), truth.number(r, c_a1)});
    }
  }
  // The session's clock: each slew.csv row is the tube bin whose true mid-bin pose it has
  // (true_ha_deg, true_dec_deg), found in order in the truth rows. The rows' own t_s counts the
  // bins the session got, so it runs slow wherever bins were lost (queue overflow at 50x).
  {
    const size_t c_ha = slew.require("true_ha_deg"), c_dec = slew.require("true_dec_deg");
    constexpr double kSameDeg = 1e-6;
    size_t next = 0;
    double t0 = 0;
    for (size_t k = 0; k < slew.rows(); ++k) {
      const double ha = slew.number(k, c_ha), dec = slew.number(k, c_dec);
      size_t r = next;
      while (r < rows.size() && !(std::abs(rows[r].ha_mid - ha) < kSameDeg &&
                                  std::abs(rows[r].dec_mid - dec) < kSameDeg)) {
        ++r;
      }
      if (r == rows.size()) {
        throw io::InputError(truth_path + ": no tube-node row (after the one of row " +
                             std::to_string(k) + ") has the true pose of row " +
                             std::to_string(k + 1) + " of " + d +
                             "slew.csv; were both written by the same scope session?");
      }
      if (k == 0) t0 = rows[r].t_end - o.bin_s;
      st.row_s.push_back(rows[r].t_end - t0);
      next = r + 1;
    }
    offset = t0;
  }
  const double session_end = st.row_s.back();

  const std::string log_path = d + "sim-scope.log";
  std::istringstream log(io::read_text_file(log_path));
  std::string line;
  bool stopped = false, gone = false;
  while (std::getline(log, line)) {
    char state[8] = {}, armed[32] = {};
    double t = 0, alt = 0;
    if (std::sscanf(line.c_str(),
                    "plumb sim: interlock pin %7s at %lf s (%31[^)]): true ha %*f dec %*f alt %lf",
                    state, &t, armed, &alt) != 4 ||
        std::string(armed) != "armed") {
      continue;
    }
    const double ts = t - offset;
    if (!stopped && std::string(state) == "stop" &&
        line.find("reason below the limit") != std::string::npos && ts > 0 && ts <= session_end) {
      stopped = true;
      st.stop_s = ts;
      st.stop_alt_deg = alt;
    } else if (stopped && std::string(state) == "go") {
      st.go_s = ts;
      gone = true;
      break;
    }
  }
  if (!stopped) {
    throw io::InputError(log_path +
                         ": no armed stop of the interlock pin for 'below the limit' "
                         "within the slew session; was plumb sim run with "
                         "--interlock-stop and the record loaded?");
  }
  if (!gone) st.go_s = std::min(session_end, st.stop_s + 10);
  double prev_end = std::nan("");
  bool have_low = false;
  for (const Row& r : rows) {
    const double t1 = r.t_end - offset;
    const double t0 = std::isnan(prev_end) ? t1 - o.bin_s : prev_end;
    prev_end = t1;
    if (t1 < st.stop_s - 4 || t0 > st.go_s + 2) continue;
    st.t_s.push_back(t1);
    st.alt_deg.push_back(r.alt_end);
    if (t0 <= st.stop_s && r.alt_start >= st.trip_deg && r.alt_end < st.trip_deg) {
      st.cross_s = t0 + (t1 - t0) * (r.alt_start - st.trip_deg) / (r.alt_start - r.alt_end);
    }
    if (t0 >= st.stop_s - o.bin_s && t1 <= st.go_s) {
      for (auto [t, a] : {std::pair{t0, r.alt_start}, std::pair{t1, r.alt_end}}) {
        if (!have_low || a < st.rest_deg) st.rest_s = t, st.rest_deg = a;
        have_low = true;
      }
    }
  }
  if (!have_low) {
    throw io::InputError(truth_path + ": no tube-node rows between the pin's stop and go");
  }
  return st;
}

std::string note_png(const Result<std::string>& png) {
  return png.ok() ? png.value() : "(not drawn: " + png.status().message() + ")";
}

// horizon-slew.png with the interlock's stop (--interlock-stop), and the report's line about
// it: the whole session (`truth`, `meas`, `lim` and the switch's decisions `trip`, on the
// session's clock st.row_s) with the trip altitude, limit - margin, the pin's stop and the
// rest; below it a close-up of the stop.
std::string horizon_slew_with_stop(const Options& o, const InterlockStop& st,
                                   const plot::Curve& truth, const plot::Curve& meas,
                                   const plot::Curve& lim, const plot::Curve& trip) {
  const std::vector<double>& t_s = st.row_s;
  auto level = [](const std::string& title, double t0, double t1, double y,
                  const std::string& style) {
    return plot::Curve{title, {t0, t1}, {y, y}, style};
  };
  // The trip altitude (limit + margin) is where the pin should stop the mount, limit - margin
  // the altitude above which it must come to rest.
  const double lo = o.limit_deg - st.margin_deg;
  auto vline = [](const std::string& title, double t, double y0, double y1,
                  const std::string& style) {
    return plot::Curve{title, {t, t}, {y0, y1}, style};
  };
  auto point = [](const std::string& title, double t, double y, const std::string& style) {
    return plot::Curve{title, {t}, {y}, style};
  };
  const std::string trip_style = "lines dt 2 lc rgb 'red'", lo_style = "lines dt 4 lc 'gray40'";
  const std::string stop_style = "lines lw 2 lc rgb 'red'",
                    go_style = "lines lw 1 lc rgb 'dark-green'";
  const std::string rest_style = "points pt 9 ps 2 lc rgb 'blue'";
  const double top = *std::max_element(truth.y.begin(), truth.y.end());
  std::vector<plot::Curve> whole = {
      truth,
      meas,
      lim,
      level("trip: limit + margin", t_s.front(), t_s.back(), st.trip_deg, trip_style),
      level("limit - margin", t_s.front(), t_s.back(), lo, lo_style),
      trip,
      vline("pin: stop", st.stop_s, lo - 6, top, stop_style),
      point("at rest (lowest true altitude)", st.rest_s, st.rest_deg, rest_style)};
  // Close up: the tube node's true altitude at each bin end (plumb sim's truth) from the
  // bins before the crossing to the pin reading go again on the way back up.
  const double z0 = (std::isnan(st.cross_s) ? st.stop_s : st.cross_s) - 0.6;
  const double z1 = st.go_s + 0.3;
  plot::Curve ztruth{"true altitude (tube bins)", {}, {}, "linespoints pt 7 ps 0.5 lw 2"};
  for (size_t k = 0; k < st.t_s.size(); ++k) {
    if (st.t_s[k] < z0 || st.t_s[k] > z1) continue;
    ztruth.x.push_back(st.t_s[k]);
    ztruth.y.push_back(st.alt_deg[k]);
  }
  plot::Curve zmeas{"altitude from the tube sensor", {}, {}, "points pt 7 ps 0.6"};
  for (size_t k = 0; k < t_s.size(); ++k) {
    if (t_s[k] < z0 || t_s[k] > z1) continue;
    zmeas.x.push_back(t_s[k]);
    zmeas.y.push_back(meas.y[k]);
  }
  double ztop = st.trip_deg + 1;
  for (double a : ztruth.y) ztop = std::max(ztop, a);
  std::vector<plot::Curve> close = {
      ztruth,
      zmeas,
      level("limit", z0, z1, o.limit_deg, "lines dt 2 lc 'black'"),
      level("trip: limit + margin", z0, z1, st.trip_deg, trip_style),
      level("limit - margin", z0, z1, lo, lo_style),
      vline("pin: stop", st.stop_s, lo - 0.3, ztop, stop_style),
      vline("pin: go again", st.go_s, lo - 0.3, ztop, go_style),
      point("at rest (lowest true altitude)", st.rest_s, st.rest_deg, rest_style)};
  if (!std::isnan(st.cross_s)) {
    close.push_back(point("true crossing of the trip altitude", st.cross_s, st.trip_deg,
                          "points pt 6 ps 2 lc rgb 'red'"));
  }
  char title[200];
  if (std::isnan(st.cross_s)) {
    std::snprintf(title, sizeof title,
                  "The stop: no true crossing of the trip altitude found before it; at rest at "
                  "%.2f deg (limit - margin %.2f deg)",
                  st.rest_deg, lo);
  } else {
    std::snprintf(title, sizeof title,
                  "The stop: pin %.0f ms after the true crossing, at rest at %.2f deg (limit - "
                  "margin %.2f deg)",
                  (st.stop_s - st.cross_s) * 1000, st.rest_deg, lo);
  }
  const std::string png = note_png(plot::panels(
      o.dir, "horizon-slew",
      {"Horizon limit along the slew session: the tube node's interlock stops it", title},
      "time (s, simulated, from the session's start)", "altitude (deg)", {whole, close}, false,
      true));
  char line[400];
  std::snprintf(line, sizeof line,
                "  interlock stop (drawn in horizon-slew.png; checked by check_stop.sh): pin "
                "stop at %.3f s of the session (true altitude %.3f deg), %.1f ms after the "
                "true crossing of the trip altitude %.3f deg; lowest true altitude %.3f deg "
                "at %.2f s (limit - margin %.3f deg); pin go again at %.3f s\n",
                st.stop_s, st.stop_alt_deg, (st.stop_s - st.cross_s) * 1000, st.trip_deg,
                st.rest_deg, st.rest_s, lo, st.go_s);
  return "  " + png + "\n" + line;
}

// Fig. 4: the sphere residual after the affine fit, magnified ×10.
std::string fig4(const Options& o, const std::string& sphere_csv) {
  sensor::FitInput in;
  in.sphere = readings(sphere_csv, false);
  sensor::FitOptions fo;
  fo.n_inter = 0;
  auto fit = sensor::fit_calibration(in, fo);
  if (!fit.ok()) return "(not drawn: affine fit failed: " + fit.status().message() + ")";
  std::vector<double> x, y, z, v;
  for (const sensor::Reading& r : in.sphere) {
    const Eigen::RowVector3d a = fit->calibration.apply(r.raw, r.temp_c);
    const double res = a.norm() - 1;
    const Eigen::RowVector3d p = a.normalized() * (1 + 10 * res);
    x.push_back(p.x());
    y.push_back(p.y());
    z.push_back(p.z());
    v.push_back(res);
  }
  return note_png(plot::sphere_points(
      o.dir, "fig4-affine-residual",
      "Fig. 4: sphere after the affine fit, residual |a|-1 magnified x10 (node " +
          std::to_string(o.tube) + ")",
      x, y, z, v, "|a| - 1 (g)"));
}

// Fig. 7: the x-axis interpolation table three ways.
std::string fig7(const Options& o, const std::string& sphere_csv, const std::string& circles_csv,
                 const sensor::Calibration& full) {
  const int n_inter = full.n_inter() > 0 ? full.n_inter() : 50;
  sensor::FitInput sphere_only;
  sphere_only.sphere = readings(sphere_csv, false);
  sensor::FitOptions naive;
  naive.n_inter = n_inter;
  naive.d0 = 0;
  naive.smoothness = 1e9;  // effectively no prior: the sphere alone decides every entry
  sensor::FitInput with_circles = sphere_only;
  with_circles.circles = readings(circles_csv, true);
  std::vector<plot::Curve> curves;
  auto add = [&](const std::string& title, const Result<sensor::FitReport>& r) {
    if (!r.ok()) return;
    const auto& t = r->calibration.tables()[0];
    plot::Curve c;
    c.title = title;
    c.style = "linespoints pt 7 ps 0.5";
    const int n = r->calibration.n_inter();
    for (int m = -n; m <= n; ++m) {
      c.x.push_back(static_cast<double>(m) / n);
      c.y.push_back(t[m + n]);
    }
    curves.push_back(c);
  };
  const Result<sensor::FitReport> naive_fit = sensor::fit_calibration(sphere_only, naive);
  add("sphere only, no prior (naive)", naive_fit);
  if (!curves.empty()) {
    // The paper's middle panel: the naive function with the entries in |t| <= D0 (where the
    // sphere gives no information) forced to zero.
    plot::Curve gap = curves.back();
    gap.title = "naive with |t| <= D0 = 0.05 forced to zero";
    gap.style = "linespoints pt 6 ps 0.6";
    for (size_t k = 0; k < gap.x.size(); ++k) {
      if (std::abs(gap.x[k]) <= 0.05) gap.y[k] = 0;
    }
    curves.push_back(gap);
  }
  sensor::FitOptions joint;
  joint.n_inter = n_inter;
  add("sphere + planar constraints (joint fit)", sensor::fit_calibration(with_circles, joint));
  return note_png(
      plot::lines(o.dir, "fig7-interpolation",
                  "Fig. 7: x-axis interpolation function, N-inter = " + std::to_string(n_inter) +
                      " (node " + std::to_string(o.tube) + ")",
                  "table abscissa t (pre-scaled raw, about g)", "C_x(t) (g)", curves));
}

// Fig. 9: the sky seen by the tube sensor: constant-δ and constant-τ curves on both sides of
// the pier, with the horizon and the limit, in Aitoff projection (azimuth 0 = south, centre).
std::string fig9(const Options& o, const mount::MountModel& m) {
  auto sky = [&](double tau, double delta, double* x, double* y) {
    const Eigen::Matrix3d r = mount::latitude_matrix(m.latitude_rad) * m.H() *
                              mount::hour_matrix(tau) * m.X() * mount::dec_matrix(delta) * m.T();
    const Eigen::Vector3d d = r.col(0);  // the optical axis in x0 south, y0 east, z0 up
    const double alt = std::asin(std::clamp(d.z(), -1.0, 1.0));
    const double lon = std::atan2(-d.y(), d.x());  // 0 south, positive towards west
    plot::aitoff(lon, alt, x, y);
  };
  std::vector<std::vector<plot::Curve>> sides(2);
  for (int side = 0; side < 2; ++side) {
    plot::Curve dec_lines{"constant declination (every 15 deg)", {}, {}, "lines lc rgb 'blue'"};
    plot::Curve ha_lines{"constant hour angle (every 2 h)", {}, {}, "lines lc rgb 'red'"};
    // One isoline: `steps` + 1 samples of (tau, delta) from `at`, on this side of the pier, cut
    // where the projection wraps around.
    auto trace = [&](plot::Curve& curve, int steps, auto at) {
      double last_x = NAN;
      for (int k = 0; k <= steps; ++k) {
        auto [tau, delta] = at(k);
        if (side == 1) {
          tau = mount::wrap_pi(tau + std::numbers::pi);
          delta = mount::wrap_pi(std::numbers::pi - delta);
        }
        double x, y;
        sky(tau, delta, &x, &y);
        if (!std::isnan(last_x) && std::abs(x - last_x) > 1) {
          curve.x.push_back(NAN);
          curve.y.push_back(NAN);
        }
        curve.x.push_back(x);
        curve.y.push_back(y);
        last_x = x;
      }
      curve.x.push_back(NAN);
      curve.y.push_back(NAN);
    };
    for (int dd = -75; dd <= 75; dd += 15) {
      trace(dec_lines, 360, [&](int k) { return std::pair((-180 + k) * kDeg, dd * kDeg); });
    }
    for (int hh = -12; hh < 12; hh += 2) {
      trace(ha_lines, 180, [&](int k) { return std::pair(hh * kHourAngle, (-90 + k) * kDeg); });
    }
    plot::Curve horizon{"horizon", {}, {}, "lines lw 3 lc rgb 'black'"};
    plot::Curve limit{"limit " + io::format_number(o.limit_deg, 3) + " deg",
                      {},
                      {},
                      "lines lw 2 dt 2 lc rgb 'dark-green'"};
    for (int k = -180; k <= 180; ++k) {
      double x, y;
      plot::aitoff(k * kDeg, 0, &x, &y);
      horizon.x.push_back(x);
      horizon.y.push_back(y);
      plot::aitoff(k * kDeg, o.limit_deg * kDeg, &x, &y);
      limit.x.push_back(x);
      limit.y.push_back(y);
    }
    sides[side] = {dec_lines, ha_lines, horizon, limit};
  }
  return note_png(plot::panels(
      o.dir, "fig9-sky-isolines",
      {"Fig. 9: pier side 1 (tau, delta), latitude " + io::format_number(m.latitude_rad / kDeg, 4),
       "pier side 2 (tau + 180, 180 - delta)"},
      "Aitoff, azimuth from south (west positive)", "altitude", sides, true));
}

int run(const Options& o) {
  const std::string d = o.dir + "/";
  std::ostringstream rep;
  rep << "plumb demo: figures against the simulator's truth\n\n";

  rep << "Calibration (held-out sphere points, not used by the fit):\n";
  const char* what[2] = {"tube", "hour-axis"};
  const int nodes[2] = {o.tube, o.hour};
  std::vector<sensor::Calibration> cals;
  std::vector<std::string> failures;
  for (int i = 0; i < 2; ++i) {
    const std::string n = std::to_string(nodes[i]);
    cals.push_back(load_cal(d + "cal-node" + n + ".json"));
    const SphereData h = read_sphere(d + "heldout-node" + n + ".csv", true);
    const campaign::CalibrationScore s =
        campaign::score_calibration(cals.back(), h.raw, h.temp, h.truth, h.sem);
    char buf[640];
    std::snprintf(buf, sizeof buf,
                  "  node %s (%s): %zu points; RMS |r|-1 raw %.4f g -> calibrated %.2e g (%.0f\")"
                  "; direction error after the frame rotation (%.0f\") RMS %.0f\", max %.0f\"\n",
                  n.c_str(), what[i], s.points, s.raw_norm_rms_g, s.norm_rms_g,
                  s.norm_rms_g / kArcsec, s.frame_rotation_rad / kArcsec, s.angle_rms_rad / kArcsec,
                  s.angle_max_rad / kArcsec);
    rep << buf;
    std::snprintf(buf, sizeof buf,
                  "    of which the held-out bins' own noise %.0f\"; the calibration's error "
                  "without it %.0f\" RMS, |a|-1 %.2e g\n",
                  s.noise_angle_rms_rad / kArcsec, s.angle_rms_net_rad / kArcsec, s.norm_rms_net_g);
    rep << buf;
    if (o.max_cal_g > 0 && !(s.norm_rms_g <= o.max_cal_g)) {
      failures.push_back("node " + n + " calibrated RMS |a|-1 " +
                         io::format_number(s.norm_rms_g, 3) + " g above " +
                         io::format_number(o.max_cal_g, 3));
    }
    // |a| − 1 does not see an error along the sphere; the direction error does.
    if (o.max_cal_arcsec > 0 && !(s.angle_rms_rad / kArcsec <= o.max_cal_arcsec)) {
      failures.push_back("node " + n + " held-out direction error RMS " +
                         io::format_number(s.angle_rms_rad / kArcsec, 3) + "\" above " +
                         io::format_number(o.max_cal_arcsec, 3) + "\"");
    }
  }
  rep << "  (paper: raw 0.021; affine 0.0021; full model 2.3-2.6e-4 g = 48-54\" with 2e-4 "
         "noise)\n\n";

  auto model_r = mount::parse_model_json(io::read_text_file(d + "model.json"));
  if (!model_r.ok()) throw io::InputError(d + "model.json: " + model_r.status().message());
  const mount::MountModel model = model_r.value();

  // Pointing: the fit's own residuals, then held-out tracking readings against truth.
  {
    const io::CsvTable t = io::read_csv(d + "obs.csv");
    double r2 = 0;
    for (size_t r = 0; r < t.rows(); ++r) {
      const Eigen::RowVector3d a =
          cals[0].apply(vec(t, r, "ax", "ay", "az"), t.number(r, t.require("temp")));
      const Eigen::RowVector3d p = mount::tube_reading(
          model, t.number(r, t.require("ha_deg")) * kDeg, t.number(r, t.require("dec_deg")) * kDeg);
      r2 += (a.normalized() - p).squaredNorm();
    }
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "Pointing fit: %zu reference positions; tube residual RMS %.2e g (%.0f\") "
                  "(paper: 0.00025 = 52\" on 23 images)\n",
                  t.rows(), std::sqrt(r2 / t.rows()), std::sqrt(r2 / t.rows()) / kArcsec);
    rep << buf;
  }
  const io::CsvTable slew = io::read_csv(d + "slew.csv");
  std::vector<Eigen::RowVector3d> tube, hour, tube_all;
  std::vector<double> tha, tdec, talt, t_s, sem;
  const size_t c_phase = slew.require("phase");
  const std::optional<size_t> c_asem = slew.find("asem"), c_hsem = slew.find("hsem");
  for (size_t r = 0; r < slew.rows(); ++r) {
    const Eigen::RowVector3d a =
        cals[0].apply(vec(slew, r, "ax", "ay", "az"), slew.number(r, slew.require("temp")));
    const Eigen::RowVector3d h =
        cals[1].apply(vec(slew, r, "hx", "hy", "hz"), slew.number(r, slew.require("htemp")));
    tube_all.push_back(a);
    talt.push_back(slew.number(r, slew.require("true_alt_deg")) * kDeg);
    t_s.push_back(slew.number(r, slew.require("t_s")));
    if (slew.text(r, c_phase) == "track") {
      tube.push_back(a);
      hour.push_back(h);
      tha.push_back(slew.number(r, slew.require("true_ha_deg")) * kDeg);
      tdec.push_back(slew.number(r, slew.require("true_dec_deg")) * kDeg);
      if (c_asem && c_hsem) {
        sem.push_back(slew.number(r, *c_asem));
        sem.push_back(slew.number(r, *c_hsem));
      }
    }
  }
  if (tube.empty() || tube_all.empty()) {
    throw io::InputError(d + "slew.csv: no tracking readings; run the slew session again");
  }
  // The solver's noise: the bins' own white noise (their median standard error) plus, in
  // quadrature, the fit's residual (calibration and model error, which averaging does not
  // remove). The model's noise_g alone is the residual of the fit's longer bins: with 0.1 s
  // bins it flags good readings as inconsistent (measured: 14 of 332 against 1).
  double white_g = 0;
  if (!sem.empty()) {
    std::vector<double> v = sem;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    white_g = v[v.size() / 2];
  }
  const double floor_g = white_g > 0 ? model.noise_g : 0;
  const campaign::PointingScore ps =
      campaign::score_pointing(model, tube, hour, tha, tdec, 1, white_g, floor_g);
  {
    char buf[320];
    std::snprintf(buf, sizeof buf,
                  "Pointing while tracking (%zu readings of %.2f s, both sensors): error on the "
                  "sky RMS %.0f\", max %.0f\"; solver's own 1-sigma RMS %.0f\"; %zu flagged\n",
                  ps.readings, o.bin_s, ps.error_rms_rad / kArcsec, ps.error_max_rad / kArcsec,
                  ps.predicted_rms_rad / kArcsec, ps.flagged);
    rep << buf;
    // The error budget: white noise of a bin (its standard error, measured), and the error
    // split into its fast part (changes between consecutive solutions) and slow part
    // (calibration and pointing model), per bin and averaged over windows of bins.
    if (white_g > 0) {
      std::snprintf(buf, sizeof buf,
                    "  error budget: white noise of one bin (median standard error, both sensors) "
                    "%.2e g per axis = %.0f\"; the fit's residual %.2e g. Solved with their sum "
                    "in quadrature as the noise (noise / sqrt(bins averaged) + residual):\n",
                    white_g, white_g / kArcsec, model.noise_g);
      rep << buf;
    }
    for (size_t w : {size_t{1}, size_t{10}, size_t{30}}) {
      const campaign::PointingScore s =
          w == 1 ? ps : campaign::score_pointing(model, tube, hour, tha, tdec, w, white_g, floor_g);
      if (s.readings == 0) continue;
      std::snprintf(buf, sizeof buf,
                    "  averaged over %3zu bin(s) (%.1f s): %3zu solutions, error RMS %4.0f\" = "
                    "fast (noise) %4.0f\" + slow (calibration, model) %4.0f\" in quadrature; "
                    "solver's 1-sigma %3.0f\"; %zu flagged\n",
                    w, w * o.bin_s, s.readings, s.error_rms_rad / kArcsec,
                    s.noise_rms_rad / kArcsec, s.systematic_rms_rad / kArcsec,
                    s.predicted_rms_rad / kArcsec, s.flagged);
      rep << buf;
    }
    rep << "\n";
    if (o.max_pointing_arcsec > 0 &&
        !(ps.error_rms_rad / kArcsec <= o.max_pointing_arcsec && ps.flagged * 10 < ps.readings)) {
      failures.push_back("pointing error RMS " + io::format_number(ps.error_rms_rad / kArcsec, 3) +
                         "\" above " + io::format_number(o.max_pointing_arcsec, 3) +
                         "\" or more than 10% flagged");
    }
  }

  // Horizon limit along the slews.
  const double margin = mount::slew_error_rad({o.slew_deg_s * kDeg, 0, o.lever_arm_m});
  const double band = o.slew_deg_s * kDeg * o.bin_s + 3 * model.noise_g;
  const campaign::HorizonScore hs = campaign::score_horizon(
      model, tube_all, talt, o.limit_deg * kDeg, o.hysteresis_deg * kDeg, margin, band);
  {
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "Horizon limit %.1f deg (hysteresis %.1f deg, slew margin %.1f\") along %zu "
                  "readings of the session: truly below %zu, switch tripped %zu; agree %zu, "
                  "within %.2f deg of the limit %zu, missed %zu, false alarms %zu; altitude "
                  "error RMS %.0f\"\n\n",
                  o.limit_deg, o.hysteresis_deg, margin / kArcsec, hs.readings, hs.true_below,
                  hs.tripped, hs.agree, band / kDeg, hs.in_band, hs.missed, hs.false_alarm,
                  hs.alt_error_rms_rad / kArcsec);
    rep << buf;
  }

  rep << "Figures:\n";
  rep << "  " << fig4(o, d + "sphere-node" + std::to_string(o.tube) + ".csv") << "\n";
  rep << "  "
      << fig7(o, d + "sphere-node" + std::to_string(o.tube) + ".csv",
              d + "circles-node" + std::to_string(o.tube) + ".csv", cals[0])
      << "\n";
  rep << "  " << fig9(o, model) << "\n";
  {
    plot::Curve pts{"tracking readings", {}, {}, "points pt 7 ps 0.5"};
    for (size_t k = 0; k < ps.dha_rad.size(); ++k) {
      pts.x.push_back(ps.dha_rad[k] / kArcsec);
      pts.y.push_back(ps.ddec_rad[k] / kArcsec);
    }
    rep << "  "
        << note_png(plot::lines(
               o.dir, "pointing-residuals", "Pointing error while tracking (solved - true)",
               "d(hour angle) cos(dec) (arcsec)", "d(declination) (arcsec)", {pts}, true))
        << "\n";
    // With the interlock's stop, on the simulator's clock from the session's start (which
    // also shows the bins the session lost); without it, on the session's count of bins.
    std::optional<InterlockStop> stop;
    if (o.interlock_stop) stop = read_interlock_stop(o, slew);
    const std::vector<double>& tx = stop ? stop->row_s : t_s;
    plot::Curve truth{"true altitude", tx, {}, "lines lw 2"};
    plot::Curve meas{"altitude from the tube sensor", tx, {}, "points pt 7 ps 0.3"};
    plot::Curve trip{"switch tripped (limit - 5 deg marks)", {}, {}, "points pt 5 ps 0.4"};
    const mount::Solver solver(model);
    for (size_t k = 0; k < tx.size(); ++k) {
      truth.y.push_back(talt[k] / kDeg);
      meas.y.push_back(solver.altitude_from_tube(tube_all[k]) / kDeg);
      if (hs.decisions[k]) {
        trip.x.push_back(tx[k]);
        trip.y.push_back(o.limit_deg - 5);
      }
    }
    const plot::Curve lim{
        "limit", {tx.front(), tx.back()}, {o.limit_deg, o.limit_deg}, "lines dt 2 lc 'black'"};
    if (!stop) {
      rep << "  "
          << note_png(plot::lines(o.dir, "horizon-slew", "Horizon limit along the slew session",
                                  "time (s, simulated)", "altitude (deg)",
                                  {truth, meas, lim, trip}))
          << "\n";
    } else {
      rep << horizon_slew_with_stop(o, *stop, truth, meas, lim, trip);
    }
  }
  rep << "\nEverything is in " << o.dir << "/ (campaign CSVs, cal-node*.json, model.json, "
      << "slew.csv, the PNGs with their .gp scripts and .dat data, this report.txt)\n";
  if (hs.missed || hs.false_alarm) {
    failures.push_back("horizon switch: " + std::to_string(hs.missed) + " missed, " +
                       std::to_string(hs.false_alarm) + " false alarms outside the band");
  }
  if (hs.true_below == 0 && !o.interlock_stop) {
    failures.push_back("the slew never went below the limit");
  } else if (hs.true_below == 0) {
    rep << "  the slew stayed above the limit: the interlock stopped it (--interlock-stop; "
           "scripts/check_stop.sh checks the stop against the truth)\n";
  }
  for (const std::string& f : failures) rep << "CHECK FAILED: " << f << "\n";
  io::write_file_atomic(d + "report.txt", rep.str());
  std::fputs(rep.str().c_str(), stdout);
  return failures.empty() ? 0 : 3;
}

const bool registered = register_command(
    "demo", "the demo's report: figures against truth and the paper's plots", [](CLI::App& app) {
      auto o = std::make_shared<Options>();
      app.require_subcommand(1);
      CLI::App* report = app.add_subcommand("report", "measure and plot what DIR holds");
      report->add_option("--dir", o->dir, "the demo's output folder")->capture_default_str();
      report->add_option("--tube", o->tube, "tube sensor node")->capture_default_str();
      report->add_option("--hour", o->hour, "hour-axis sensor node")->capture_default_str();
      report->add_option("--limit", o->limit_deg, "horizon limit, degrees")->capture_default_str();
      report->add_option("--slew-speed", o->slew_deg_s, "the session's slew speed, deg/s")
          ->capture_default_str();
      report->add_option("--bin-s", o->bin_s, "the session's bin length, s")->capture_default_str();
      report->add_option("--max-cal-g", o->max_cal_g,
                         "fail (exit 3) if a held-out calibrated RMS |a|-1 exceeds this");
      report->add_option("--max-cal-arcsec", o->max_cal_arcsec,
                         "fail (exit 3) if a held-out calibrated direction error RMS (after the "
                         "frame rotation) exceeds this, arcsec");
      report->add_option("--max-pointing-arcsec", o->max_pointing_arcsec,
                         "fail (exit 3) if the tracking pointing error RMS exceeds this");
      report->add_flag("--interlock-stop", o->interlock_stop,
                       "the slew was stopped by the tube node's interlock (plumb sim "
                       "--interlock-stop): do not require it to go below the limit, and "
                       "draw the stop in horizon-slew.png (from DIR/sim-scope.log, "
                       "interlock-show.log and truth-scope.csv)");
      auto cal_path = std::make_shared<std::string>();
      auto heldout_path = std::make_shared<std::string>();
      CLI::App* score = app.add_subcommand(
          "score-cal", "one calibration against held-out sphere points with truth (gx, gy, gz)");
      score->add_option("--cal", *cal_path, "calibration file (plumb calibrate)")->required();
      score->add_option("--heldout", *heldout_path, "campaign file with truth columns")->required();
      return [o, score, cal_path, heldout_path] {
        if (!score->parsed()) return run(*o);
        const sensor::Calibration cal = load_cal(*cal_path);
        const SphereData h = read_sphere(*heldout_path, true);
        const campaign::CalibrationScore s =
            campaign::score_calibration(cal, h.raw, h.temp, h.truth, h.sem);
        std::printf(
            "%zu points; RMS |r|-1 raw %.4f g -> calibrated %.3e g (%.1f\"); direction "
            "error after the frame rotation (%.0f\") RMS %.1f\", max %.0f\"; held-out "
            "noise %.1f\"; net of it %.1f\", |a|-1 %.2e g\n",
            s.points, s.raw_norm_rms_g, s.norm_rms_g, s.norm_rms_g / kArcsec,
            s.frame_rotation_rad / kArcsec, s.angle_rms_rad / kArcsec, s.angle_max_rad / kArcsec,
            s.noise_angle_rms_rad / kArcsec, s.angle_rms_net_rad / kArcsec, s.norm_rms_net_g);
        return 0;
      };
    });

}  // namespace demo_cmd
}  // namespace plumb::cli
