// The mount model file: versioned JSON (docs/formats.md, "Mount model file").
#include <Eigen/LU>
#include <cmath>
#include <nlohmann/json.hpp>

#include "core/units.h"
#include "mount/model.h"
#include "mount/rotation.h"

namespace plumb::mount {
namespace {

using nlohmann::json;
using plumb::units::kArcsec;
using plumb::units::kDeg;

json matrix_json(const Eigen::Matrix3d& m) {
  json rows = json::array();
  for (int r = 0; r < 3; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2)});
  return rows;
}

Status bad(const std::string& what) { return Status(StatusCode::kInvalidInput, what); }

// A finite number at key `key` of object `o`, or an error naming `path`.
Status get_number(const json& o, const char* key, const std::string& path, double* out,
                  bool required = true) {
  auto it = o.find(key);
  if (it == o.end()) {
    if (!required) return Status::Ok();
    return bad("missing key '" + path + key + "'; add it (see docs/formats.md)");
  }
  if (!it->is_number() || !std::isfinite(it->get<double>()))
    return bad("key '" + path + key + "' must be a finite number, found " + it->dump());
  *out = it->get<double>();
  return Status::Ok();
}

Status get_rotation(const json& o, const char* key, Eigen::Matrix3d* out) {
  auto it = o.find(key);
  if (it == o.end()) return bad(std::string("missing key '") + key + "'; add the 3x3 matrix");
  const json& m = *it;
  if (!m.is_array() || m.size() != 3)
    return bad(std::string("key '") + key + "' must be a 3x3 array of rows");
  for (int r = 0; r < 3; ++r) {
    if (!m[r].is_array() || m[r].size() != 3)
      return bad(std::string("key '") + key + "' row " + std::to_string(r) +
                 " must have 3 numbers");
    for (int c = 0; c < 3; ++c) {
      if (!m[r][c].is_number() || !std::isfinite(m[r][c].get<double>()))
        return bad(std::string("key '") + key + "' [" + std::to_string(r) + "][" +
                   std::to_string(c) + "] must be a finite number");
      (*out)(r, c) = m[r][c].get<double>();
    }
  }
  const double err = (out->transpose() * *out - Eigen::Matrix3d::Identity()).norm();
  if (err > 1e-6 || out->determinant() < 0)
    return bad(std::string("key '") + key + "' is not a rotation matrix (|AᵀA − I| = " +
               std::to_string(err) + "); write an orthonormal matrix with det = +1");
  *out = nearest_rotation(*out);
  return Status::Ok();
}

}  // namespace

std::string model_to_json(const MountModel& m) {
  json j;
  j["format"] = "plumb-mount-model";
  j["version"] = MountModel::kFormatVersion;
  j["latitude_deg"] = m.latitude_rad / kDeg;
  json terms = json::object();
  for (int k = 0; k < kTermCount; ++k) {
    const TermInfo& info = term_info(k);
    json t;
    t["value_rad"] = m.terms[k];
    t["sigma_rad"] = m.sigma[k];
    t["value_arcsec"] = m.terms[k] / kArcsec;
    t["fitted"] = m.fitted[k];
    if (*info.tpoint) t["tpoint"] = info.tpoint;
    terms[info.letter] = t;
  }
  j["terms"] = terms;
  j["tube_attitude"] = matrix_json(m.tube_attitude);
  j["hour_attitude"] = m.has_hour_sensor ? matrix_json(m.hour_attitude) : json(nullptr);
  j["noise_g"] = m.noise_g;
  json fit;
  fit["observations"] = m.fit.observations;
  fit["parameters"] = m.fit.parameters;
  fit["rms_g"] = m.fit.rms_g;
  fit["rms_arcsec"] = m.fit.rms_g / kArcsec;
  fit["noise_g"] = m.fit.noise_g;
  fit["bic"] = m.fit.bic;
  fit["gauge"] = m.fit.gauge;
  j["fit"] = fit;
  return j.dump(2) + "\n";
}

namespace {

Result<MountModel> parse_model(const json& j) {
  if (!j.is_object()) return bad("the top level must be a JSON object");
  if (j.value("format", std::string()) != "plumb-mount-model")
    return bad("key 'format' must be \"plumb-mount-model\"; is this a mount model file?");
  double version = 0;
  if (Status s = get_number(j, "version", "", &version); !s.ok()) return s;
  if (version != MountModel::kFormatVersion)
    return bad("key 'version' is " + j["version"].dump() + "; this plumb reads version " +
               std::to_string(MountModel::kFormatVersion) + " (refit or upgrade plumb)");
  MountModel m;
  double lat_deg = 0;
  if (Status s = get_number(j, "latitude_deg", "", &lat_deg); !s.ok()) return s;
  if (std::abs(lat_deg) >= 89.0)
    return bad("key 'latitude_deg' = " + std::to_string(lat_deg) +
               " is within 1 degree of a pole, where an equatorial mount cannot be solved");
  m.latitude_rad = lat_deg * kDeg;
  auto terms = j.find("terms");
  if (terms == j.end() || !terms->is_object())
    return bad("missing object 'terms'; add it (an empty object means an ideal mount)");
  for (auto it = terms->begin(); it != terms->end(); ++it) {
    const int k = term_from_letter(it.key());
    if (k < 0) return bad("unknown term 'terms." + it.key() + "'; known: a..i, tf");
    if (!it->is_object()) return bad("'terms." + it.key() + "' must be an object");
    const std::string path = "terms." + it.key() + ".";
    if (Status s = get_number(*it, "value_rad", path, &m.terms[k]); !s.ok()) return s;
    if (Status s = get_number(*it, "sigma_rad", path, &m.sigma[k], false); !s.ok()) return s;
    if (std::abs(m.terms[k]) > 0.1)
      return bad("'" + path + "value_rad' = " + std::to_string(m.terms[k]) +
                 " is not a small angle (|x| > 0.1 rad); refit the model");
    m.fitted[k] = it->value("fitted", false);
  }
  if (Status s = get_rotation(j, "tube_attitude", &m.tube_attitude); !s.ok()) return s;
  auto hour = j.find("hour_attitude");
  if (hour != j.end() && !hour->is_null()) {
    if (Status s = get_rotation(j, "hour_attitude", &m.hour_attitude); !s.ok()) return s;
    m.has_hour_sensor = true;
  }
  if (Status s = get_number(j, "noise_g", "", &m.noise_g); !s.ok()) return s;
  if (!(m.noise_g > 0 && m.noise_g < 0.1))
    return bad("key 'noise_g' must be in (0, 0.1) g, found " + j["noise_g"].dump());
  if (auto fit = j.find("fit"); fit != j.end() && fit->is_object()) {
    m.fit.observations = fit->value("observations", 0);
    m.fit.parameters = fit->value("parameters", 0);
    m.fit.rms_g = fit->value("rms_g", 0.0);
    m.fit.noise_g = fit->value("noise_g", 0.0);
    m.fit.bic = fit->value("bic", 0.0);
    if (auto g = fit->find("gauge"); g != fit->end() && g->is_array())
      for (const auto& line : *g)
        if (line.is_string()) m.fit.gauge.push_back(line.get<std::string>());
  }
  return m;
}

}  // namespace

Result<MountModel> parse_model_json(std::string_view text) {
  json j;
  try {
    j = json::parse(text.begin(), text.end());
  } catch (const json::parse_error& e) {
    return bad("byte " + std::to_string(e.byte) + ": malformed JSON; " +
               "a model file is written by 'plumb pointing fit'");
  }
  try {
    return parse_model(j);
  } catch (const json::exception& e) {
    return bad(std::string("a key has the wrong type (") + e.what() + ")");
  }
}

}  // namespace plumb::mount
