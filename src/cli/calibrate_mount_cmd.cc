// plumb calibrate --mount: the self-calibration of one mount campaign (selfcal/selfcal.h).
#include "cli/calibrate_mount_cmd.h"

#include <sys/stat.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli/command.h"
#include "core/rotation.h"
#include "core/units.h"
#include "io/csv.h"
#include "mount/model.h"
#include "selfcal/campaign.h"
#include "selfcal/selfcal.h"
#include "sensor/calibration.h"

namespace plumb::cli::calibrate_mount {
namespace {

using units::kArcsec;
using units::kDeg;

selfcal::NodeFile read_node_file(const std::string& path) {
  Result<selfcal::NodeFile> f = selfcal::parse_node_file(io::read_text_file(path), path);
  if (!f.ok()) throw io::InputError(f.status().message());
  return std::move(f).value();
}

// The plate solves of --refs onto the campaign's solve poses: by a 'point' column, or the k-th
// reference to the k-th pose that asked for a solve. The references are the sky side (the
// normal pier); a pose on the other side of the pier gets (ha + 180, 180 − dec).
void apply_refs(const std::string& path, selfcal::MountCampaign* c) {
  const io::CsvTable t = io::read_csv(path);
  const size_t ha = t.require("ha_deg"), dec = t.require("dec_deg");
  const auto point = t.find("point");
  std::map<int, size_t> by_point;
  for (size_t i = 0; i < c->rows.size(); ++i) by_point[c->rows[i].tube.point] = i;
  std::vector<size_t> solve_rows;
  for (size_t i = 0; i < c->rows.size(); ++i)
    if (c->rows[i].tube.solve) solve_rows.push_back(i);
  if (!point && t.rows() != solve_rows.size())
    throw io::InputError(path + ": " + std::to_string(t.rows()) +
                         " references, but the campaign has " + std::to_string(solve_rows.size()) +
                         " plate-solve poses; give one per pose in order, or a 'point' column");
  for (selfcal::PoseRow& p : c->rows) p.tube.has_solved = false;
  for (size_t r = 0; r < t.rows(); ++r) {
    size_t row = 0;
    if (point) {
      const double v = t.number(r, *point);
      auto it = by_point.find(static_cast<int>(v));
      if (v != std::floor(v) || it == by_point.end())
        throw io::InputError(t.where(r) + ": column 'point': " + t.text(r, *point) +
                             " is not a point of the campaign");
      row = it->second;
    } else {
      row = solve_rows[r];
    }
    selfcal::NodeRow& n = c->rows[row].tube;
    double tau = t.number(r, ha) * kDeg, delta = t.number(r, dec) * kDeg;
    if (n.side == 1) {
      tau += units::kPi;
      delta = units::kPi - delta;
    }
    n.has_solved = true;
    n.solved_tau_rad = wrap_pi(tau);
    n.solved_delta_rad = wrap_pi(delta);
  }
}

void make_dir(const std::string& dir) {
  if (::mkdir(dir.c_str(), 0755) != 0 && errno != EEXIST)
    throw io::InputError(dir + ": cannot create the output directory: " + std::strerror(errno));
}

std::string fmt(double v, int digits = 4) { return io::format_number(v, digits); }

}  // namespace

int run(const Args& a) {
  std::string tube_path, hour_path;
  if (a.inputs.size() == 2) {
    if (!a.nodes.empty())
      throw CommandError("--sensors goes with a file prefix; two files name themselves");
    tube_path = a.inputs[0];
    hour_path = a.inputs[1];
  } else {
    if (a.nodes.size() != 2)
      throw CommandError("--mount " + a.inputs[0] +
                         ": a prefix needs --sensors TUBE,HOUR (the nodes of the campaign's "
                         "--sensors), or give the two files, the tube sensor's first");
    tube_path = a.inputs[0] + "-node" + std::to_string(a.nodes[0]) + ".csv";
    hour_path = a.inputs[0] + "-node" + std::to_string(a.nodes[1]) + ".csv";
  }
  const selfcal::NodeFile tube = read_node_file(tube_path);
  const selfcal::NodeFile hour = read_node_file(hour_path);
  Result<selfcal::MountCampaign> joined = selfcal::join_campaign(tube, hour);
  if (!joined.ok()) throw io::InputError(joined.status().message());
  selfcal::MountCampaign c = std::move(joined).value();
  if (!a.refs.empty()) apply_refs(a.refs, &c);
  int solved = 0;
  for (const auto& p : c.rows) solved += p.tube.has_solved;
  std::printf(
      "read %zu poses of both sensors (%d plate-solved) from %s and %s; latitude %.4f deg\n",
      c.rows.size(), solved, tube_path.c_str(), hour_path.c_str(), c.latitude_rad / kDeg);
  if (c.tube_only || c.hour_only)
    std::printf("note: %d points only in %s, %d only in %s (a run cut short): left out\n",
                c.tube_only, tube_path.c_str(), c.hour_only, hour_path.c_str());

  Result<selfcal::SelfCalibration> fit = selfcal::fit_self_calibration(c, {});
  if (!fit.ok())
    throw CommandError("cannot self-calibrate from " + tube_path + " and " + hour_path + ": " +
                       fit.status().message());
  const selfcal::SelfCalibration& s = fit.value();
  const sensor::Calibration& cal = s.tube;
  std::printf("tube sensor: N_inter %d, %d parameters; %s\n", cal.n_inter(), cal.parameter_count(),
              cal.stats.selection.c_str());
  std::printf(
      "  residual RMS |a| - 1 %.3e g, planar %.3e g, noise floor %.3e g, model error "
      "%.3e g per axis\n",
      cal.stats.residual_rms_g, cal.stats.planar_rms_g, cal.stats.noise_floor_g, cal.model_sigma_g);
  std::printf("  predicted calibration error of a direction: %.1f arcsec RMS (1 sigma)\n",
              cal.stats.predicted_angle_rms_rad / kArcsec);
  const char* axis = "xyz";
  std::printf("  covered region (table input per axis; readings outside are flagged):");
  for (int k = 0; k < 3; ++k)
    std::printf(" %c [%s, %s]", axis[k], fmt((*cal.covered())[k][0]).c_str(),
                fmt((*cal.covered())[k][1]).c_str());
  std::printf("\n");
  const mount::FitResult& p = s.pointing;
  std::printf("pointing (tube sensor, %d plate-solved readings, %d left out as outliers):\n",
              s.references, static_cast<int>(p.excluded.size()));
  for (const mount::ParameterEstimate& e : p.free)
    std::printf("  %-6s %-6s %10.2f +- %.2f arcsec\n", e.name.c_str(), e.tpoint.c_str(),
                e.value / kArcsec, e.sigma / kArcsec);
  if (!p.unobservable.empty()) {
    std::printf("unobservable, fixed at 0 by the gauge (SVD null space dimension %d):\n",
                p.null_space_dimension);
    for (const mount::Unobservable& u : p.unobservable)
      std::printf("  %s = %s: %s\n", u.parameter.c_str(), u.equals.c_str(), u.why.c_str());
  }
  std::printf(
      "  residual RMS %.3g g = %.1f arcsec per channel; systematic beyond the white "
      "noise %.3g g\n",
      p.rms_g, p.rms_g / kArcsec, s.systematic_g);
  std::printf(
      "hour-axis sensor: tau model of order K = %d (%s); %d readings, residual %.1f "
      "arcsec RMS, model error %.1f arcsec\n",
      s.hour.order, s.hour.selection.c_str(), s.hour_samples, s.hour.rms_rad / kArcsec,
      s.hour.model_sigma_rad / kArcsec);
  for (const std::string& m : s.messages) std::printf("note: %s\n", m.c_str());
  std::printf(
      "predicted on-sky error of one bin of both sensors: %.1f arcsec RMS over the "
      "campaign's poses (1 sigma)\n",
      s.predicted_sky_rms_rad / kArcsec);

  make_dir(a.out_dir);
  const std::string dir = a.out_dir + "/";
  io::write_file_atomic(dir + "tube.json", sensor::calibration_to_json(cal));
  io::write_file_atomic(dir + "hour.json", selfcal::hour_model_to_json(s.hour));
  io::write_file_atomic(dir + "model.json", mount::model_to_json(p.model));
  nlohmann::json j;
  j["format"] = "plumb-selfcal";
  j["version"] = 1;
  j["tube"] = "tube.json";
  j["hour"] = "hour.json";
  j["model"] = "model.json";
  j["latitude_deg"] = c.latitude_rad / kDeg;
  j["systematic_g"] = s.systematic_g;
  j["predicted_sky_rms_arcsec"] = s.predicted_sky_rms_rad / kArcsec;
  j["campaign"] = {{"tube", tube_path},
                   {"hour", hour_path},
                   {"plan", c.plan},
                   {"poses", c.rows.size()},
                   {"references", s.references}};
  j["messages"] = s.messages;
  io::write_file_atomic(dir + "selfcal.json", j.dump(1) + "\n");
  std::printf("wrote %stube.json, hour.json, model.json, selfcal.json\n", dir.c_str());
  return 0;
}

}  // namespace plumb::cli::calibrate_mount
