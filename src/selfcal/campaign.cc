#include "selfcal/campaign.h"

#include <cmath>
#include <cstdlib>
#include <map>
#include <optional>

#include "core/units.h"
#include "io/csv.h"

namespace plumb::selfcal {
namespace {

using units::kDeg;

Status bad(const std::string& message) { return Status(StatusCode::kInvalidInput, message); }

// The '# plan:' line's text, or empty.
std::string plan_line(std::string_view text) {
  constexpr std::string_view kKey = "# plan: ";
  while (!text.empty()) {
    const size_t eol = text.find('\n');
    std::string_view line = text.substr(0, eol);
    text = eol == std::string_view::npos ? std::string_view() : text.substr(eol + 1);
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.remove_suffix(1);
    if (line.empty()) continue;
    if (line[0] != '#') break;  // the header
    if (line.substr(0, kKey.size()) == kKey) return std::string(line.substr(kKey.size()));
  }
  return {};
}

std::optional<PoseKind> parse_kind(const std::string& s) {
  for (PoseKind k :
       {PoseKind::kDwell, PoseKind::kTauSweep, PoseKind::kDecSweep, PoseKind::kTransit})
    if (s == pose_kind_name(k)) return k;
  return std::nullopt;
}

}  // namespace

const char* pose_kind_name(PoseKind kind) {
  switch (kind) {
    case PoseKind::kDwell:
      return "dwell";
    case PoseKind::kTauSweep:
      return "tau_sweep";
    case PoseKind::kDecSweep:
      return "dec_sweep";
    case PoseKind::kTransit:
      break;
  }
  return "transit";
}

Result<NodeFile> parse_node_file(std::string_view text, const std::string& path) {
  NodeFile f;
  f.path = path;
  f.plan = plan_line(text);
  if (f.plan.rfind("mount ", 0) != 0)
    return bad(path + ": not a mount campaign file (its '# plan:' line is '" + f.plan +
               "', not 'mount ...'); give the files `plumb campaign mount` wrote");
  {
    const size_t at = f.plan.find(" lat=");
    char* end = nullptr;
    const std::string lat = at == std::string::npos ? "" : f.plan.substr(at + 5);
    const double lat_deg = std::strtod(lat.c_str(), &end);
    if (at == std::string::npos || end == lat.c_str() || !std::isfinite(lat_deg) ||
        std::abs(lat_deg) >= 90)
      return bad(path + ": the '# plan:' line has no latitude (lat=DEGREES); the file is damaged");
    f.latitude_rad = lat_deg * kDeg;
  }
  Result<sensor::SensorType> type = sensor::readings_sensor_type(text);
  if (!type.ok()) {
    const std::string& m = type.status().message();
    return bad(path + ":" + (m.rfind("line ", 0) == 0 ? m.substr(5) : " " + m));
  }
  f.sensor = type.value();
  try {
    const io::CsvTable t = io::CsvTable::parse(text, path);
    const size_t c_point = t.require("point"), c_kind = t.require("kind"),
                 c_group = t.require("group"), c_index = t.require("index"),
                 c_side = t.require("side"), c_cha = t.require("cmd_ha_deg"),
                 c_cdec = t.require("cmd_dec_deg"), c_solve = t.require("solve"),
                 cx = t.require("x"), cy = t.require("y"), cz = t.require("z"),
                 csx = t.require("sx"), csy = t.require("sy"), csz = t.require("sz"),
                 cn = t.require("n"), ctemp = t.require("temp");
    const auto c_ha = t.find("ha_deg"), c_dec = t.find("dec_deg");
    const auto gx = t.find("gx"), gy = t.find("gy"), gz = t.find("gz");
    const auto tha = t.find("true_ha_deg"), tdec = t.find("true_dec_deg");
    for (size_t r = 0; r < t.rows(); ++r) {
      NodeRow row;
      row.line = t.line(r);
      auto integer = [&](size_t c) {
        const double v = t.number(r, c);
        if (v != std::floor(v) || std::abs(v) > 1e9)
          throw io::InputError(t.where(r) + ": column '" + t.columns()[c] + "': '" + t.text(r, c) +
                               "' is not a whole number");
        return static_cast<int>(v);
      };
      row.point = integer(c_point);
      const std::optional<PoseKind> kind = parse_kind(t.text(r, c_kind));
      if (!kind)
        throw io::InputError(t.where(r) + ": column 'kind': '" + t.text(r, c_kind) +
                             "' is not dwell, tau_sweep, dec_sweep or transit");
      row.kind = *kind;
      row.group = integer(c_group);
      row.index = integer(c_index);
      row.side = integer(c_side);
      row.cmd_tau_rad = t.number(r, c_cha) * kDeg;
      row.cmd_delta_rad = t.number(r, c_cdec) * kDeg;
      row.solve = integer(c_solve) != 0;
      if (c_ha && c_dec && !t.text(r, *c_ha).empty() && !t.text(r, *c_dec).empty()) {
        row.has_solved = true;
        row.solved_tau_rad = t.number(r, *c_ha) * kDeg;
        row.solved_delta_rad = t.number(r, *c_dec) * kDeg;
      }
      const int n = integer(cn);
      if (n < 1)
        throw io::InputError(t.where(r) + ": column 'n': " + std::to_string(n) +
                             " samples; a bin has at least one");
      const Eigen::RowVector3d mean(t.number(r, cx), t.number(r, cy), t.number(r, cz));
      const Eigen::RowVector3d spread(t.number(r, csx), t.number(r, csy), t.number(r, csz));
      if (spread.minCoeff() < 0)
        throw io::InputError(t.where(r) +
                             ": a negative spread (sx, sy, sz are standard "
                             "deviations)");
      row.reading = sensor::bin_reading(mean, spread, n, t.number(r, ctemp));
      if (gx && gy && gz && !t.text(r, *gx).empty()) {
        row.has_truth = true;
        row.truth_g = {t.number(r, *gx), t.number(r, *gy), t.number(r, *gz)};
        if (tha && tdec && !t.text(r, *tha).empty()) {
          row.true_tau_rad = t.number(r, *tha) * kDeg;
          row.true_delta_rad = t.number(r, *tdec) * kDeg;
        }
      }
      f.rows.push_back(row);
    }
  } catch (const io::InputError& e) {
    return bad(e.what());
  }
  if (f.rows.empty()) return bad(path + ": no rows; run (or resume) the campaign first");
  return f;
}

Result<MountCampaign> join_campaign(const NodeFile& tube, const NodeFile& hour) {
  if (tube.plan != hour.plan)
    return bad(tube.path + " and " + hour.path +
               " belong to different campaigns (their '# plan:' lines differ); give the two "
               "files of one `plumb campaign mount` run");
  MountCampaign c;
  c.plan = tube.plan;
  c.latitude_rad = tube.latitude_rad;
  c.tube_sensor = tube.sensor;
  c.hour_sensor = hour.sensor;
  std::map<int, const NodeRow*> by_point;
  for (const NodeRow& r : hour.rows) {
    if (by_point.count(r.point))
      return bad(hour.path + ":" + std::to_string(r.line) + ": point " + std::to_string(r.point) +
                 " appears twice; the file is damaged");
    by_point[r.point] = &r;
  }
  std::map<int, bool> seen;
  for (const NodeRow& t : tube.rows) {
    if (seen.count(t.point))
      return bad(tube.path + ":" + std::to_string(t.line) + ": point " + std::to_string(t.point) +
                 " appears twice; the file is damaged");
    seen[t.point] = true;
    auto it = by_point.find(t.point);
    if (it == by_point.end()) {
      ++c.tube_only;
      continue;
    }
    const NodeRow& h = *it->second;
    if (h.kind != t.kind || h.group != t.group || h.index != t.index ||
        std::abs(h.cmd_tau_rad - t.cmd_tau_rad) > 1e-9 ||
        std::abs(h.cmd_delta_rad - t.cmd_delta_rad) > 1e-9)
      return bad(tube.path + ":" + std::to_string(t.line) + " and " + hour.path + ":" +
                 std::to_string(h.line) + ": point " + std::to_string(t.point) +
                 " is a different pose in the two files; give the two files of one campaign");
    PoseRow p;
    p.tube = t;
    p.hour = h.reading;
    p.hour_has_truth = h.has_truth;
    p.hour_truth_g = h.truth_g;
    c.rows.push_back(p);
  }
  for (const NodeRow& h : hour.rows)
    if (!seen.count(h.point)) ++c.hour_only;
  if (c.rows.empty())
    return bad(tube.path + " and " + hour.path + " have no point in common; nothing to fit");
  return c;
}

}  // namespace plumb::selfcal
