// The calibration file: (de)serialisation of Calibration to versioned JSON (docs/formats.md).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "core/units.h"
#include "sensor/calibration.h"
#include "sensor/gravity.h"

namespace plumb::sensor {
namespace {

using nlohmann::json;
using plumb::units::kArcsec;
using plumb::units::kDeg;
using plumb::units::kPi;

constexpr const char* kFormatName = "plumb-calibration";
constexpr const char* kSymNames[6] = {"xx", "yy", "zz", "xy", "xz", "yz"};

json vec3(const Eigen::RowVector3d& v) { return json::array({v(0), v(1), v(2)}); }

// Writes a parameter vector laid out as cal.parameters() into the file's structure. Used for
// the values and, with the same layout, for their 1σ uncertainties.
json param_blocks(const Calibration& cal, const Eigen::VectorXd& p) {
  json out;
  json a;
  for (int i = 0; i < 6; ++i) a[kSymNames[i]] = p(i);
  out["affine"] = {{"A", a}, {"d", json::array({p(6), p(7), p(8)})}};
  if (cal.n_inter() > 0) {
    int n = cal.table_size();
    json t = {{"order", table_order_name(cal.order())}, {"n_inter", cal.n_inter()}};
    const char* ax[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
      json col = json::array();
      for (int m = 0; m < n; ++m) col.push_back(p(cal.table_offset() + k * n + m));
      t[ax[k]] = col;
    }
    out["tables"] = t;
  } else {
    out["tables"] = nullptr;
  }
  if (cal.thermal()) {
    int o = cal.thermal_offset();
    json da;
    for (int i = 0; i < 6; ++i) da[kSymNames[i]] = p(o + i);
    out["thermal"] = {{"t0_c", cal.t0_c()},
                      {"dA_per_k", da},
                      {"dd_per_k", json::array({p(o + 6), p(o + 7), p(o + 8)})}};
  } else {
    out["thermal"] = nullptr;
  }
  return out;
}

json stats_json(const FitStats& s) {
  json st = json::array();
  for (const auto& g : s.stages)
    st.push_back({{"name", g.name}, {"rms_g", g.rms_g}, {"parameters", g.parameters}});
  json val = json::array();
  for (const auto& c : s.validation)
    val.push_back({{"n_inter", c.n_inter},
                   {"smoothness", c.smoothness},
                   {"heldout_rms_g", c.heldout_rms_g},
                   {"heldout_chi2", c.heldout_chi2}});
  return {{"points_total", s.points_total},
          {"points_used", s.points_used},
          {"points_rejected_outlier", s.points_rejected_outlier},
          {"points_rejected_moving", s.points_rejected_moving},
          {"points_restored_moving", s.points_restored_moving},
          {"moving_variance_ratio_limit", s.moving_variance_ratio_limit},
          {"circle_points_used", s.circle_points_used},
          {"circle_runs_rejected", s.circle_runs_rejected},
          {"stages", st},
          {"noise_floor_g", s.noise_floor_g},
          {"residual_rms_g", s.residual_rms_g},
          {"planar_rms_g", s.planar_rms_g},
          {"iterations", s.iterations},
          {"reduced_chi2", s.reduced_chi2},
          {"predicted_angle_rms_arcsec", s.predicted_angle_rms_rad / kArcsec},
          {"predicted_angle_max_arcsec", s.predicted_angle_max_rad / kArcsec},
          {"declared_noise_ratio", s.declared_ratio},
          {"noise_scale", s.noise_scale},
          {"model_sigma_g", s.model_sigma_g},
          {"wander_sigma_g", s.wander_sigma_g},
          {"diagnosis", s.diagnosis},
          {"validation", val},
          {"smoothness", s.smoothness},
          {"smoothness_sigma_g", s.smoothness_sigma_g},
          {"selection", s.selection},
          {"order_choice", s.order_choice}};
}

// The parameter correlations, cov(i, j)/(σ_i σ_j), as the file keeps them: the strictly upper
// triangle row by row (row i holds j = i+1 .. count−1), rounded to 5 decimals, one row a line.
constexpr double kCorrelationScale = 1e5;
constexpr const char* kCorrelationSlot = "\"@correlation@\"";

std::string correlation_text(const Eigen::MatrixXd& cov, int indent) {
  const int n = static_cast<int>(cov.rows());
  const std::string pad(indent, ' ');
  std::string out = "[";
  char buf[32];
  for (int i = 0; i + 1 < n; ++i) {
    out += (i ? ",\n" : "\n") + pad + "  [";
    for (int j = i + 1; j < n; ++j) {
      const double si = std::sqrt(cov(i, i)), sj = std::sqrt(cov(j, j));
      const double rho = si > 0 && sj > 0 ? cov(i, j) / (si * sj) : 0.0;
      const long q = std::lround(std::clamp(rho, -1.0, 1.0) * kCorrelationScale);
      std::string t = "0";
      if (q != 0) {
        std::snprintf(buf, sizeof buf, "%.5f", q / kCorrelationScale);
        t = buf;
        while (t.back() == '0') t.pop_back();
        if (t.back() == '.') t.pop_back();
      }
      if (j > i + 1) out += ",";
      out += t;
    }
    out += "]";
  }
  out += "\n" + pad + "]";
  return out;
}

// Reading: every accessor throws a Bad with the JSON path of the offending key.
struct Bad {
  std::string what;
};

const json& need(const json& j, const char* key, const std::string& path) {
  if (!j.is_object() || !j.contains(key)) throw Bad{"missing key '" + path + key + "'"};
  return j.at(key);
}

double num(const json& j, const std::string& path) {
  if (!j.is_number()) throw Bad{"'" + path + "' must be a number"};
  double v = j.get<double>();
  if (!std::isfinite(v)) throw Bad{"'" + path + "' is not finite"};
  return v;
}

Eigen::RowVector3d read_vec3(const json& j, const std::string& path) {
  if (!j.is_array() || j.size() != 3) throw Bad{"'" + path + "' must be an array of 3 numbers"};
  return {num(j[0], path + "[0]"), num(j[1], path + "[1]"), num(j[2], path + "[2]")};
}

// Fills p (layout of cal) from the structure written by param_blocks.
void read_param_blocks(const json& j, const Calibration& cal, Eigen::VectorXd& p,
                       const std::string& path) {
  const json& aff = need(j, "affine", path);
  const json& a = need(aff, "A", path + "affine.");
  for (int i = 0; i < 6; ++i)
    p(i) = num(need(a, kSymNames[i], path + "affine.A."), path + "affine.A." + kSymNames[i]);
  Eigen::RowVector3d d = read_vec3(need(aff, "d", path + "affine."), path + "affine.d");
  for (int k = 0; k < 3; ++k) p(6 + k) = d(k);
  if (cal.n_inter() > 0) {
    const json& t = need(j, "tables", path);
    int n = cal.table_size();
    const char* ax[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
      std::string where = path + "tables." + ax[k];
      const json& col = need(t, ax[k], path + "tables.");
      if (!col.is_array() || static_cast<int>(col.size()) != n)
        throw Bad{"'" + where + "' must be an array of 2·n_inter+1 = " + std::to_string(n) +
                  " numbers"};
      for (int m = 0; m < n; ++m)
        p(cal.table_offset() + k * n + m) = num(col[m], where + "[" + std::to_string(m) + "]");
    }
  }
  if (cal.thermal()) {
    const json& th = need(j, "thermal", path);
    const json& da = need(th, "dA_per_k", path + "thermal.");
    int o = cal.thermal_offset();
    for (int i = 0; i < 6; ++i)
      p(o + i) = num(need(da, kSymNames[i], path + "thermal.dA_per_k."),
                     path + "thermal.dA_per_k." + kSymNames[i]);
    Eigen::RowVector3d dd =
        read_vec3(need(th, "dd_per_k", path + "thermal."), path + "thermal.dd_per_k");
    for (int k = 0; k < 3; ++k) p(o + 6 + k) = dd(k);
  }
}

}  // namespace

std::string calibration_to_json(const Calibration& cal) {
  json j;
  j["format"] = kFormatName;
  j["version"] = Calibration::kFormatVersion;
  j["output_units"] = "local gravity at the calibration site";
  j["sensor"] = sensor_type_name(cal.sensor);
  j["prescale"] = {{"offset", vec3(cal.raw_offset())}, {"scale", vec3(cal.raw_scale())}};
  json blocks = param_blocks(cal, cal.parameters());
  for (auto& [k, v] : blocks.items()) j[k] = v;
  if (cal.calibration_site()) {
    const Site& s = *cal.calibration_site();
    j["site"] = {{"latitude_deg", s.latitude_rad / kDeg},
                 {"height_m", s.height_m},
                 {"normal_gravity_m_s2", normal_gravity(s.latitude_rad, s.height_m)}};
  } else {
    j["site"] = nullptr;
  }
  if (cal.sigma.size() == cal.parameter_count())
    j["uncertainty_1sigma"] = param_blocks(cal, cal.sigma);
  else
    j["uncertainty_1sigma"] = nullptr;
  j["model_sigma_g"] = cal.model_sigma_g;
  if (cal.covered() || !cal.covered_bands().empty()) {  // absent: everything is covered
    json c = json::object();
    if (cal.covered()) {
      json t = json::array();
      for (const Calibration::Interval& i : *cal.covered()) t.push_back({i[0], i[1]});
      c["table_input"] = t;
    } else {
      c["table_input"] = nullptr;
    }
    json bands = json::array();
    for (const Calibration::Band& b : cal.covered_bands())
      bands.push_back({{"axis", vec3(b.axis)}, {"range", {b.range[0], b.range[1]}}});
    c["bands"] = bands;
    j["covered"] = c;
  }
  j["fit"] = stats_json(cal.stats);
  const int np = cal.parameter_count();
  const bool with_correlation = cal.sigma.size() == np && cal.covariance.rows() == np &&
                                cal.covariance.cols() == np && np > 1;
  if (with_correlation) j["correlation"] = "@correlation@";
  std::string text = j.dump(2) + "\n";
  if (with_correlation) {
    const size_t at = text.find(kCorrelationSlot);
    text.replace(at, std::string(kCorrelationSlot).size(), correlation_text(cal.covariance, 2));
  }
  return text;
}

Result<Calibration> parse_calibration_json(std::string_view text) {
  json j;
  try {
    j = json::parse(text.begin(), text.end());
  } catch (const json::parse_error& e) {
    return Status(StatusCode::kInvalidInput,
                  "byte " + std::to_string(e.byte) + ": not valid JSON; " + e.what());
  }
  try {
    if (!j.is_object() || !j.contains("format") || j["format"] != kFormatName)
      throw Bad{"not a plumb calibration file (key 'format' must be \"" + std::string(kFormatName) +
                "\")"};
    const json& ver = need(j, "version", "");
    if (!ver.is_number_integer() || ver.get<int>() < Calibration::kOldestFormatVersion ||
        ver.get<int>() > Calibration::kFormatVersion)
      throw Bad{"unsupported 'version' " + ver.dump() + " (this plumb reads versions " +
                std::to_string(Calibration::kOldestFormatVersion) + " to " +
                std::to_string(Calibration::kFormatVersion) + ")"};
    Calibration cal;
    const json& pre = need(j, "prescale", "");
    Eigen::RowVector3d off = read_vec3(need(pre, "offset", "prescale."), "prescale.offset");
    Eigen::RowVector3d scale = read_vec3(need(pre, "scale", "prescale."), "prescale.scale");
    if (scale.minCoeff() <= 0) throw Bad{"'prescale.scale' must be positive"};
    cal.set_prescale(off, scale);
    const json& tables = need(j, "tables", "");
    if (!tables.is_null()) {
      const json& n = need(tables, "n_inter", "tables.");
      if (!n.is_number_integer() || n.get<int>() < 1 || n.get<int>() > 10000)
        throw Bad{"'tables.n_inter' must be an integer in 1..10000"};
      const json& order = need(tables, "order", "tables.");
      TableOrder o;
      if (order == "after_affine")
        o = TableOrder::kAfterAffine;
      else if (order == "before_affine")
        o = TableOrder::kBeforeAffine;
      else
        throw Bad{"'tables.order' must be \"after_affine\" or \"before_affine\""};
      cal.set_tables(n.get<int>(), o);
    }
    const json& thermal = need(j, "thermal", "");
    if (!thermal.is_null())
      cal.set_thermal(true, num(need(thermal, "t0_c", "thermal."), "thermal.t0_c"));
    Eigen::VectorXd p(cal.parameter_count());
    read_param_blocks(j, cal, p, "");
    cal.set_parameters(p);
    if (j.contains("site") && !j["site"].is_null()) {
      const json& s = j["site"];
      Site site;
      site.latitude_rad = num(need(s, "latitude_deg", "site."), "site.latitude_deg") * kDeg;
      site.height_m = num(need(s, "height_m", "site."), "site.height_m");
      if (std::abs(site.latitude_rad) > kPi / 2) throw Bad{"'site.latitude_deg' out of ±90"};
      cal.set_calibration_site(site);
    }
    if (j.contains("uncertainty_1sigma") && !j["uncertainty_1sigma"].is_null()) {
      Eigen::VectorXd s(cal.parameter_count());
      read_param_blocks(j["uncertainty_1sigma"], cal, s, "uncertainty_1sigma.");
      cal.sigma = s;
    }
    if (j.contains("correlation") && !j["correlation"].is_null()) {
      const int np = cal.parameter_count();
      if (cal.sigma.size() != np) throw Bad{"'correlation' needs 'uncertainty_1sigma'"};
      const json& rows = j["correlation"];
      if (!rows.is_array() || static_cast<int>(rows.size()) != np - 1)
        throw Bad{"'correlation' must be an array of parameter count − 1 = " +
                  std::to_string(np - 1) + " rows"};
      Eigen::MatrixXd cov = cal.sigma.cwiseAbs2().asDiagonal();
      for (int i = 0; i + 1 < np; ++i) {
        const std::string where = "correlation[" + std::to_string(i) + "]";
        const json& row = rows[i];
        if (!row.is_array() || static_cast<int>(row.size()) != np - 1 - i)
          throw Bad{"'" + where + "' must be an array of " + std::to_string(np - 1 - i) +
                    " numbers (the correlations with the later parameters)"};
        for (int k = 0; k < np - 1 - i; ++k) {
          const double rho = num(row[k], where + "[" + std::to_string(k) + "]");
          if (std::abs(rho) > 1)
            throw Bad{"'" + where + "[" + std::to_string(k) + "]' is not within [-1, 1]"};
          cov(i, i + 1 + k) = cov(i + 1 + k, i) = rho * cal.sigma(i) * cal.sigma(i + 1 + k);
        }
      }
      cal.covariance = cov;
    }
    if (j.contains("sensor")) {  // absent in files written before plumb recorded it
      const json& t = j["sensor"];
      const std::optional<SensorType> type =
          t.is_string() ? parse_sensor_type(t.get<std::string>()) : std::nullopt;
      if (!type)
        throw Bad{"'sensor' must be \"mma8453q\", \"mma8451q\", \"adxl355\" or \"unknown\", got " +
                  t.dump()};
      cal.sensor = *type;
    }
    if (j.contains("model_sigma_g")) {
      cal.model_sigma_g = num(j["model_sigma_g"], "model_sigma_g");
      if (!(cal.model_sigma_g >= 0)) throw Bad{"'model_sigma_g' must be 0 or positive"};
    }
    if (j.contains("covered") && !j["covered"].is_null()) {  // absent: everything is covered
      const json& c = j["covered"];
      if (!c.is_object())
        throw Bad{
            "'covered' must be an object {\"table_input\": ..., \"bands\": [...]}, or "
            "absent"};
      std::optional<std::array<Calibration::Interval, 3>> table;
      auto interval = [&](const json& v, const std::string& where) {
        if (!v.is_array() || v.size() != 2) throw Bad{"'" + where + "' must be [LO, HI]"};
        const Calibration::Interval i = {num(v[0], where + "[0]"), num(v[1], where + "[1]")};
        if (!(i[0] <= i[1])) throw Bad{"'" + where + "' must have LO <= HI"};
        return i;
      };
      if (c.contains("table_input") && !c["table_input"].is_null()) {
        const json& t = c["table_input"];
        if (!t.is_array() || t.size() != 3)
          throw Bad{"'covered.table_input' must be [[LO, HI], [LO, HI], [LO, HI]] (x, y, z)"};
        table.emplace();
        for (size_t k = 0; k < 3; ++k)
          (*table)[k] = interval(t[k], "covered.table_input[" + std::to_string(k) + "]");
      }
      std::vector<Calibration::Band> bands;
      if (c.contains("bands")) {
        const json& b = c["bands"];
        if (!b.is_array()) throw Bad{"'covered.bands' must be an array"};
        for (size_t k = 0; k < b.size(); ++k) {
          const std::string where = "covered.bands[" + std::to_string(k) + "]";
          Calibration::Band band;
          band.axis = read_vec3(need(b[k], "axis", where + "."), where + ".axis");
          if (std::abs(band.axis.norm() - 1) > 1e-6)
            throw Bad{"'" + where + ".axis' must be a unit vector"};
          band.axis.normalize();
          band.range = interval(need(b[k], "range", where + "."), where + ".range");
          bands.push_back(band);
        }
      }
      cal.set_covered(table, bands);
    }
    if (j.contains("fit") && j["fit"].is_object()) {
      const json& f = j["fit"];
      auto get = [&](const char* k, auto& v) {
        if (f.contains(k) && f[k].is_number()) v = f[k].get<std::decay_t<decltype(v)>>();
      };
      get("points_total", cal.stats.points_total);
      get("points_used", cal.stats.points_used);
      get("points_rejected_outlier", cal.stats.points_rejected_outlier);
      get("points_rejected_moving", cal.stats.points_rejected_moving);
      get("points_restored_moving", cal.stats.points_restored_moving);
      get("moving_variance_ratio_limit", cal.stats.moving_variance_ratio_limit);
      get("noise_floor_g", cal.stats.noise_floor_g);
      get("residual_rms_g", cal.stats.residual_rms_g);
      get("planar_rms_g", cal.stats.planar_rms_g);
      get("declared_noise_ratio", cal.stats.declared_ratio);
      get("noise_scale", cal.stats.noise_scale);
      get("model_sigma_g", cal.stats.model_sigma_g);
      get("wander_sigma_g", cal.stats.wander_sigma_g);
      get("smoothness", cal.stats.smoothness);
      get("smoothness_sigma_g", cal.stats.smoothness_sigma_g);
      if (f.contains("diagnosis") && f["diagnosis"].is_string())
        cal.stats.diagnosis = f["diagnosis"].get<std::string>();
      if (f.contains("selection") && f["selection"].is_string())
        cal.stats.selection = f["selection"].get<std::string>();
      double a = 0;
      get("predicted_angle_rms_arcsec", a);
      cal.stats.predicted_angle_rms_rad = a * kArcsec;
      a = 0;
      get("predicted_angle_max_arcsec", a);
      cal.stats.predicted_angle_max_rad = a * kArcsec;
    }
    return cal;
  } catch (const Bad& b) {
    return Status(StatusCode::kInvalidInput, b.what);
  } catch (const json::exception& e) {
    return Status(StatusCode::kInvalidInput, std::string("malformed calibration: ") + e.what());
  }
}

}  // namespace plumb::sensor
