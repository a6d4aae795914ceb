#include "interlock/convert.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/units.h"
#include "protocol/wire.h"

namespace plumb::interlock {
namespace {

Status invalid(const std::string& message) { return {StatusCode::kInvalidInput, message}; }

// round(v), or false when it does not fit |v| < limit.
bool to_int(double v, double limit, int32_t* out) {
  const double r = std::round(v);
  if (!std::isfinite(r) || std::fabs(r) >= limit) return false;
  *out = static_cast<int32_t>(r);
  return true;
}

std::string fmt(const char* f, double a, double b = 0) {
  char buf[200];
  std::snprintf(buf, sizeof buf, f, a, b);
  return buf;
}

}  // namespace

Eigen::RowVector3d optical_axis_in_sensor(const mount::MountModel& model) {
  return model.tube_attitude.row(0);
}

TableLine table_line(const sensor::Calibration& cal, int axis) {
  TableLine l;
  const int n = cal.n_inter();
  if (n == 0) return l;
  const std::vector<double>& t = cal.tables()[axis];
  // Least squares over t uniform in [−1, 1] (a component of directions uniform on the sphere
  // is uniform in [−1, 1]), sampled densely: the table is piecewise linear with nodes at m/N.
  constexpr int kSamples = 4001;
  double st = 0, sy = 0, stt = 0, sty = 0;
  for (int i = 0; i < kSamples; ++i) {
    const double x = -1 + 2.0 * i / (kSamples - 1);
    const double pos = std::min(std::max((x + 1) * n, 0.0), 2.0 * n);
    const int left = std::min(static_cast<int>(pos), 2 * n - 1);
    const double f = pos - left;
    const double y = (1 - f) * t[left] + f * t[left + 1];
    st += x;
    sy += y;
    stt += x * x;
    sty += x * y;
  }
  l.slope = (kSamples * sty - st * sy) / (kSamples * stt - st * st);
  l.offset = (sy - l.slope * st) / kSamples;
  return l;
}

sensor::Calibration affine_subset(const sensor::Calibration& cal) {
  sensor::Calibration out = cal;
  Eigen::VectorXd p = cal.parameters();
  const int n = cal.n_inter();
  for (int k = 0; k < 3 && n > 0; ++k) {
    const TableLine l = table_line(cal, k);
    for (int m = -n; m <= n; ++m)
      p(cal.table_offset() + k * cal.table_size() + m + n) = l.offset + l.slope * m / n;
  }
  out.set_parameters(p);
  out.sigma.resize(0);
  out.covariance.resize(0, 0);
  return out;
}

Result<Conversion> make_interlock_config(const sensor::Calibration& cal,
                                         const Eigen::RowVector3d& optical_axis_sensor,
                                         const InterlockOptions& opt) {
  using units::kDeg;
  const double trip = opt.limit_rad + opt.margin_rad;
  const double clear = trip + opt.hysteresis_rad;
  if (!std::isfinite(trip) || !std::isfinite(clear) || opt.hysteresis_rad < 0 ||
      opt.margin_rad < 0 || trip < -90 * kDeg || clear > 90 * kDeg)
    return invalid(
        fmt("interlock: limit + margin %.4g° and + hysteresis %.4g° must lie in "
            "[-90°, 90°], margin and hysteresis ≥ 0",
            trip / kDeg, clear / kDeg));
  if (!(opt.norm_tolerance > 0 && opt.norm_tolerance <= 0.5))
    return invalid(
        fmt("interlock: norm tolerance %.4g g must lie in (0, 0.5]", opt.norm_tolerance));
  const uint16_t cpg = protocol::counts_per_g(opt.range_code);
  if (cpg == 0) return invalid(fmt("interlock: range code %g is not 0, 1 or 2", opt.range_code));
  const double axis_norm = optical_axis_sensor.norm();
  if (!(std::fabs(axis_norm - 1) < 1e-6))
    return invalid(
        fmt("interlock: the optical axis must be a unit vector (|o| = %.9g)", axis_norm));

  Conversion c;
  const double rs = cal.raw_scale().mean();
  if (opt.counts_per_raw_unit > 0) {
    c.counts_per_raw_unit = opt.counts_per_raw_unit;
  } else if (rs > 0.5 && rs < 2) {
    c.counts_per_raw_unit = cpg;  // g at the node's nominal scale
  } else if (rs > 0.5 * cpg && rs < 2.0 * cpg) {
    c.counts_per_raw_unit = 1;  // wire counts
  } else {
    return invalid(fmt(
        "interlock: the calibration's raw_scale (%.6g) says its raw readings are neither g at "
        "the node's nominal scale (≈ 1) nor wire counts (≈ %g per g): the node works in its own "
        "counts; refit the calibration on the node's bins or give counts_per_raw_unit",
        rs, cpg));
  }
  const double cpu = c.counts_per_raw_unit;

  // u = (c − cpu·ro)·D, v = u·(I + A) + d = (c − o0)·K with K = D·(I + A), o0 = cpu·ro − d·K⁻¹
  // (Eq. 3); out = gs·[v·(I + τ·Ȧ) + τ·ḋ] = gs·(c − o0)·(K + τ·K·Ȧ) + gs·τ·ḋ (Eq. 17, 18):
  // exactly the node's form.
  // The tables' straight-line part C_k(t) ≈ c0_k + c1_k·t (table_line), G = diag(1 + c1):
  // after the affine step w = v·G + c0, so K = D·(I + A)·G and d' = d·G + c0; before it
  // v = u·G + c0, so K = D·G·(I + A) and d' = c0·(I + A) + d.
  Eigen::Matrix3d D = Eigen::Matrix3d::Zero(), G = Eigen::Matrix3d::Identity();
  Eigen::RowVector3d c0 = Eigen::RowVector3d::Zero();
  for (int k = 0; k < 3; ++k) {
    D(k, k) = 1 / (cpu * cal.raw_scale()(k));
    const TableLine l = table_line(cal, k);
    G(k, k) += l.slope;
    c0(k) = l.offset;
  }
  const Eigen::Matrix3d IA = Eigen::Matrix3d::Identity() + cal.affine_matrix();
  const bool after = cal.order() == sensor::TableOrder::kAfterAffine;
  const Eigen::Matrix3d K = after ? Eigen::Matrix3d(D * IA * G) : Eigen::Matrix3d(D * G * IA);
  const Eigen::RowVector3d d1 = after ? Eigen::RowVector3d(cal.affine_offset() * G + c0)
                                      : Eigen::RowVector3d(c0 * IA + cal.affine_offset());
  const Eigen::Matrix3d Kinv = K.inverse();
  const Eigen::RowVector3d o0 = cpu * cal.raw_offset() - d1 * Kinv;
  const double gs = cal.gravity_scale();
  Eigen::Matrix3d Kdot = Eigen::Matrix3d::Zero();
  Eigen::RowVector3d ddot = Eigen::RowVector3d::Zero();
  if (cal.thermal()) {
    Kdot = K * cal.thermal_matrix();
    if (opt.per_axis_thermal) {
      Kdot = Eigen::Matrix3d(Kdot.diagonal().asDiagonal());
      c.notes.push_back("thermal cross terms dropped (per-axis thermal gain only)");
    }
    ddot = gs * cal.thermal_offset_per_k();
  }
  if (cal.n_inter() > 0)
    c.notes.push_back("per-axis tables (N_inter = " + std::to_string(cal.n_inter()) +
                      ") replaced by their straight-line part");

  firmware::InterlockConfig& f = c.config;
  f.range_code = opt.range_code;
  f.thermal = cal.thermal();
  // Field scalings (interlock.h): o Q16 counts; M = gs·K·2^36 (a in 2^-22 g from x in Q16
  // counts through >> 30); Ṁ = gs·K·Ȧ·2^44 (per 1/256 K, >> 16); ḋ = gs·ḋ[g/K]·2^30 (a in
  // 2^-22 g, per 1/256 K, >> 16).
  // Bounds keep every intermediate in its integer over |counts| ≤ 512 and −40…125 °C
  // (|τ| ≤ 165·256 < 2^16): |o| < 2^26, |ḋ| < 2^26, |M| + |Ṁ|·165·256/2^16 < 2^31 − 1.
  constexpr double k2_26 = 67108864.0, k2_31 = 2147483647.0;
  for (int k = 0; k < 3; ++k) {
    if (!to_int(o0(k) * 65536, k2_26, &f.offset[k]))
      return invalid(fmt("interlock: offset of axis %g is %.6g counts (at most 1024)", k, o0(k)));
    if (!to_int(ddot(k) * 1073741824.0, k2_26, &f.offset_dot[k]))
      return invalid(
          fmt("interlock: thermal offset of axis %g is %.6g g/K (at most 0.06)", k, ddot(k)));
  }
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) {
      const int e = 3 * j + k;
      const double m = gs * K(j, k) * 68719476736.0;         // 2^36
      const double md = gs * Kdot(j, k) * 17592186044416.0;  // 2^44
      if (!to_int(md, k2_31, &f.matrix_dot[e]) ||
          !to_int(m, k2_31 - std::fabs(md) * 165 * 256 / 65536 - 1, &f.matrix[e]))
        return invalid(
            fmt("interlock: matrix element %g is %.6g per count, too large for the "
                "node's fields (check the calibration's units)",
                e, gs * K(j, k)));
    }
  f.t0 = static_cast<int16_t>(std::lround(cal.t0_c() * 128));
  const Eigen::RowVector3d axis = optical_axis_sensor / axis_norm;
  for (int k = 0; k < 3; ++k) f.axis[k] = static_cast<int32_t>(std::lround(axis(k) * 1073741824.0));
  f.sin_trip = static_cast<int32_t>(std::lround(std::sin(trip) * 1073741824.0));
  f.sin_clear = static_cast<int32_t>(std::lround(std::sin(clear) * 1073741824.0));
  const double lo = 1 - opt.norm_tolerance, hi = 1 + opt.norm_tolerance;
  f.norm_lo = static_cast<uint32_t>(std::floor(lo * lo * 268435456.0));
  f.norm_hi = static_cast<uint32_t>(std::ceil(hi * hi * 268435456.0));
  return c;
}

firmware::InterlockBin make_bin(const Eigen::RowVector3d& counts, int n, double temp_c,
                                uint8_t range_code) {
  firmware::InterlockBin b;
  b.n = static_cast<uint16_t>(n);
  for (int k = 0; k < 3; ++k) b.sum[k] = static_cast<int32_t>(std::llround(counts(k) * n));
  b.temp_lo = b.temp_hi = static_cast<int16_t>(std::lround(temp_c * 128));
  b.status = protocol::bin_status_with_config(0, range_code, 0);
  return b;
}

double reading_altitude_rad(const firmware::InterlockReading& r) {
  const double p = r.p / 4194304.0;
  const double a = std::sqrt(r.norm / 268435456.0);
  return std::asin(std::max(-1.0, std::min(1.0, p / a)));
}

Eigen::RowVector3d reading_force_g(const firmware::InterlockReading& r) {
  return Eigen::RowVector3d(r.a[0], r.a[1], r.a[2]) / 4194304.0;
}

}  // namespace plumb::interlock
