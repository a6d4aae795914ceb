#include "sensor/calibration.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "sensor/gravity.h"

namespace plumb::sensor {
namespace {

// Symmetric-matrix parameter p (0..5 = xx yy zz xy xz yz): the row vector u·E_p.
inline Eigen::RowVector3d sym_basis_times(const Eigen::RowVector3d& u, int p) {
  switch (p) {
    case 0:
      return {u(0), 0, 0};
    case 1:
      return {0, u(1), 0};
    case 2:
      return {0, 0, u(2)};
    case 3:
      return {u(1), u(0), 0};
    case 4:
      return {u(2), 0, u(0)};
    default:
      return {0, u(2), u(1)};
  }
}

constexpr int kSymI[6] = {0, 1, 2, 0, 0, 1};
constexpr int kSymJ[6] = {0, 1, 2, 1, 2, 2};

void set_sym(Eigen::Matrix3d& m, int p, double v) {
  m(kSymI[p], kSymJ[p]) = v;
  m(kSymJ[p], kSymI[p]) = v;
}

}  // namespace

const char* sensor_type_name(SensorType type) {
  switch (type) {
    case SensorType::kMma8453q:
      return "mma8453q";
    case SensorType::kMma8451q:
      return "mma8451q";
    case SensorType::kAdxl355:
      return "adxl355";
    case SensorType::kUnknown:
      break;
  }
  return "unknown";
}

std::optional<SensorType> parse_sensor_type(std::string_view name) {
  for (SensorType t :
       {SensorType::kUnknown, SensorType::kMma8453q, SensorType::kMma8451q, SensorType::kAdxl355})
    if (name == sensor_type_name(t)) return t;
  return std::nullopt;
}

bool sensor_types_match(SensorType calibrated, SensorType data) {
  return calibrated == data || calibrated == SensorType::kUnknown || data == SensorType::kUnknown;
}

Result<SensorType> readings_sensor_type(std::string_view text) {
  constexpr std::string_view kBlank = " \t\r";
  constexpr std::string_view kKey = "sensor:";
  std::optional<SensorType> found;
  int line_no = 0;
  while (!text.empty()) {
    ++line_no;
    const size_t eol = text.find('\n');
    std::string_view line = text.substr(0, eol);
    text = eol == std::string_view::npos ? std::string_view() : text.substr(eol + 1);
    const size_t first = line.find_first_not_of(kBlank);
    if (first == std::string_view::npos) continue;
    if (line[first] != '#') break;  // the header: comments after it do not declare the file
    std::string_view body = line.substr(first + 1);
    body.remove_prefix(std::min(body.size(), body.find_first_not_of(kBlank)));
    if (body.substr(0, kKey.size()) != kKey) continue;
    std::string_view name = body.substr(kKey.size());
    name.remove_prefix(std::min(name.size(), name.find_first_not_of(kBlank)));
    name = name.substr(0, name.find_last_not_of(kBlank) + 1);
    const std::optional<SensorType> t = parse_sensor_type(name);
    if (!t)
      return Status(StatusCode::kInvalidInput,
                    "line " + std::to_string(line_no) + ": unknown sensor '" + std::string(name) +
                        "' (known: mma8453q, mma8451q, adxl355, unknown)");
    if (found && *found != *t)
      return Status(StatusCode::kInvalidInput,
                    "line " + std::to_string(line_no) + ": a second '# sensor:' line says '" +
                        std::string(name) + "', an earlier one '" + sensor_type_name(*found) +
                        "'; keep the one that is true");
    found = t;
  }
  return found.value_or(SensorType::kUnknown);
}

const char* table_order_name(TableOrder order) {
  return order == TableOrder::kAfterAffine ? "after_affine" : "before_affine";
}

Calibration::Calibration()
    : raw_offset_(0, 0, 0),
      raw_scale_(1, 1, 1),
      A_(Eigen::Matrix3d::Zero()),
      d_(0, 0, 0),
      dA_(Eigen::Matrix3d::Zero()),
      dd_(0, 0, 0) {}

void Calibration::set_prescale(const Eigen::RowVector3d& offset, const Eigen::RowVector3d& scale) {
  PLUMB_CHECK(scale.minCoeff() > 0);
  raw_offset_ = offset;
  raw_scale_ = scale;
}

void Calibration::set_tables(int n_inter, TableOrder order) {
  PLUMB_CHECK(n_inter >= 0);
  n_inter_ = n_inter;
  order_ = order;
  for (auto& t : table_) t.assign(table_size(), 0.0);
}

void Calibration::set_thermal(bool enabled, double t0_c) {
  thermal_ = enabled;
  t0_c_ = t0_c;
  dA_.setZero();
  dd_.setZero();
}

void Calibration::set_calibration_site(std::optional<Site> site) {
  cal_site_ = site;
  gravity_scale_ = 1;
}

// Eq. 18 (to first order; gravity.h): the ratio of normal gravity at the two sites.
Result<Calibration> Calibration::relocated(const Site& use) const {
  if (!cal_site_)
    return Status(StatusCode::kInvalidInput,
                  "the calibration records no site; recalibrate with the site given");
  Calibration out = *this;
  out.gravity_scale_ = normal_gravity(cal_site_->latitude_rad, cal_site_->height_m) /
                       normal_gravity(use.latitude_rad, use.height_m);
  return out;
}

int Calibration::parameter_count() const { return 9 + 3 * table_size() + (thermal_ ? 9 : 0); }

Eigen::VectorXd Calibration::parameters() const {
  Eigen::VectorXd p(parameter_count());
  for (int i = 0; i < 6; ++i) p(i) = A_(kSymI[i], kSymJ[i]);
  for (int k = 0; k < 3; ++k) p(6 + k) = d_(k);
  int n = table_size();
  for (int k = 0; k < 3; ++k)
    for (int m = 0; m < n; ++m) p(9 + k * n + m) = table_[k][m];
  if (thermal_) {
    int o = thermal_offset();
    for (int i = 0; i < 6; ++i) p(o + i) = dA_(kSymI[i], kSymJ[i]);
    for (int k = 0; k < 3; ++k) p(o + 6 + k) = dd_(k);
  }
  return p;
}

void Calibration::set_parameters(const Eigen::VectorXd& p) {
  PLUMB_CHECK(p.size() == parameter_count());
  for (int i = 0; i < 6; ++i) set_sym(A_, i, p(i));
  for (int k = 0; k < 3; ++k) d_(k) = p(6 + k);
  int n = table_size();
  for (int k = 0; k < 3; ++k)
    for (int m = 0; m < n; ++m) table_[k][m] = p(9 + k * n + m);
  if (thermal_) {
    int o = thermal_offset();
    for (int i = 0; i < 6; ++i) set_sym(dA_, i, p(o + i));
    for (int k = 0; k < 3; ++k) dd_(k) = p(o + 6 + k);
  }
}

std::vector<std::string> Calibration::parameter_names() const {
  static const char* sym[6] = {"xx", "yy", "zz", "xy", "xz", "yz"};
  static const char* ax[3] = {"x", "y", "z"};
  std::vector<std::string> names;
  for (auto s : sym) names.push_back(std::string("A_") + s);
  for (auto a : ax) names.push_back(std::string("d_") + a);
  for (auto a : ax)
    for (int m = -n_inter_; m <= n_inter_ && n_inter_ > 0; ++m)
      names.push_back(std::string("C_") + a + "[" + std::to_string(m) + "]");
  if (thermal_) {
    for (auto s : sym) names.push_back(std::string("dA_") + s + "/dT");
    for (auto a : ax) names.push_back(std::string("dd_") + a + "/dT");
  }
  return names;
}

// Eqs. 8–12: the table term C_L·(R − t/Δ) + C_R·(t/Δ − L) of Eq. 8 (Eq. 9, Eq. 10 for the y
// and z channels), with L = floor(t/Δ) of Eq. 11, clamped so that |t| > 1 extrapolates the
// outermost interval, and R = L + 1 of Eq. 12.
// With a covered interval, t is first held inside it (the table is constant beyond the edge,
// and so has no slope there).
double Calibration::table_value(int axis, double t, double* slope, int* left, double* frac) const {
  bool held = false;
  if (covered_) {
    const Interval& c = (*covered_)[axis];
    if (t < c[0] || t > c[1]) {
      t = std::clamp(t, c[0], c[1]);
      held = true;
    }
  }
  double s = t * n_inter_;  // t / Δ
  int l = static_cast<int>(std::floor(s));
  if (l < -n_inter_) l = -n_inter_;
  if (l > n_inter_ - 1) l = n_inter_ - 1;
  double f = s - l;
  const auto& c = table_[axis];
  double cl = c[l + n_inter_], cr = c[l + 1 + n_inter_];
  *slope = held ? 0.0 : (cr - cl) * n_inter_;
  *left = l + n_inter_;
  *frac = f;
  return cl * (1 - f) + cr * f;
}

Eigen::RowVector3d Calibration::apply_sparse(const Eigen::RowVector3d& raw, double temp_c,
                                             SparseJacobian* jac) const {
  Eigen::RowVector3d u = (raw - raw_offset_).cwiseQuotient(raw_scale_);
  double dt = thermal_ ? temp_c - t0_c_ : 0.0;
  Eigen::Matrix3d M = Eigen::Matrix3d::Identity();
  if (thermal_) M += dt * dA_;  // the thermal term of Eq. 17, below
  const bool tables = n_inter_ > 0;
  const int n = table_size();
  double slope[3] = {0, 0, 0}, frac[3] = {0, 0, 0};
  int left[3] = {0, 0, 0};
  Eigen::RowVector3d w;
  Eigen::RowVector3d v;  // input of the affine step (before) or of the tables (after)
  if (order_ == TableOrder::kAfterAffine || !tables) {
    v = u + u * A_ + d_;  // Eq. 3
    w = v;
    if (tables)  // Eqs. 8–10 (Eq. 8, Eq. 9, Eq. 10) on the affine output
      for (int k = 0; k < 3; ++k) w(k) += table_value(k, v(k), &slope[k], &left[k], &frac[k]);
  } else {
    v = u;  // Eqs. 8–10 (Eq. 8, Eq. 9, Eq. 10) on each raw channel, then Eq. 3
    for (int k = 0; k < 3; ++k) v(k) += table_value(k, u(k), &slope[k], &left[k], &frac[k]);
    w = v + v * A_ + d_;
  }
  // Eq. 17 generalised: the paper's k·Â, k = (T − T0)/(Tc − T0), is (T − T0)·Ȧ here.
  Eigen::RowVector3d out = w * M;
  if (thermal_) out += dt * dd_;
  out *= gravity_scale_;  // Eq. 18 (relocated)
  if (!jac) return out;

  // d out / d p: the functions f_i(r) of Eqs. 4–6 (Eq. 4, Eq. 5, Eq. 6) at this reading.
  const double g = gravity_scale_;
  int c = 0;
  auto put = [&](int index, const Eigen::RowVector3d& value) {
    jac->index[c] = index;
    jac->value[c] = value;
    ++c;
  };
  if (order_ == TableOrder::kAfterAffine || !tables) {
    Eigen::RowVector3d gain(1 + slope[0], 1 + slope[1], 1 + slope[2]);
    for (int p = 0; p < 6; ++p) put(p, g * (sym_basis_times(u, p).cwiseProduct(gain) * M));
    for (int k = 0; k < 3; ++k) put(6 + k, g * gain(k) * M.row(k));
    if (tables)
      for (int k = 0; k < 3; ++k) {
        put(9 + k * n + left[k], g * (1 - frac[k]) * M.row(k));
        put(9 + k * n + left[k] + 1, g * frac[k] * M.row(k));
      }
  } else {
    Eigen::Matrix3d IA = Eigen::Matrix3d::Identity() + A_;
    Eigen::Matrix3d IAM = IA * M;
    for (int p = 0; p < 6; ++p) put(p, g * (sym_basis_times(v, p) * M));
    for (int k = 0; k < 3; ++k) put(6 + k, g * M.row(k));
    for (int k = 0; k < 3; ++k) {
      put(9 + k * n + left[k], g * (1 - frac[k]) * IAM.row(k));
      put(9 + k * n + left[k] + 1, g * frac[k] * IAM.row(k));
    }
  }
  if (thermal_) {
    int o = thermal_offset();
    for (int p = 0; p < 6; ++p) put(o + p, g * dt * sym_basis_times(w, p));
    for (int k = 0; k < 3; ++k) put(o + 6 + k, g * dt * Eigen::RowVector3d::Unit(k));
  }
  jac->count = c;
  return out;
}

void Calibration::set_covered(std::optional<std::array<Interval, 3>> table_input,
                              std::vector<Band> bands) {
  if (table_input)
    for (const Interval& c : *table_input) PLUMB_CHECK(c[0] <= c[1]);
  for (const Band& b : bands)
    PLUMB_CHECK(std::abs(b.axis.norm() - 1) < 1e-9 && b.range[0] <= b.range[1]);
  covered_ = table_input;
  bands_ = std::move(bands);
}

Eigen::RowVector3d Calibration::table_input(const Eigen::RowVector3d& raw) const {
  const Eigen::RowVector3d u = (raw - raw_offset_).cwiseQuotient(raw_scale_);
  if (order_ == TableOrder::kAfterAffine && n_inter_ > 0) return u + u * A_ + d_;  // Eq. 3
  return u;
}

bool Calibration::covers(const Eigen::RowVector3d& raw, double temp_c) const {
  if (covered_) {
    const Eigen::RowVector3d t = table_input(raw);
    for (int k = 0; k < 3; ++k)
      if (!(t(k) >= (*covered_)[k][0] && t(k) <= (*covered_)[k][1])) return false;
  }
  if (bands_.empty()) return true;
  const Eigen::RowVector3d a = apply(raw, temp_c);
  const double n = a.norm();
  for (const Band& b : bands_) {
    const double c = a.dot(b.axis) / n;
    if (!(c >= b.range[0] && c <= b.range[1])) return false;
  }
  return true;
}

Eigen::RowVector3d Calibration::apply(const Eigen::RowVector3d& raw, double temp_c) const {
  return apply_sparse(raw, temp_c, nullptr);
}

Eigen::RowVector3d Calibration::apply_with_jacobian(const Eigen::RowVector3d& raw, double temp_c,
                                                    Eigen::MatrixXd* jac) const {
  SparseJacobian sj;
  Eigen::RowVector3d out = apply_sparse(raw, temp_c, &sj);
  jac->setZero(3, parameter_count());
  for (int i = 0; i < sj.count; ++i) jac->col(sj.index[i]) += sj.value[i].transpose();
  return out;
}

double Calibration::direction_sigma_rad(const Eigen::RowVector3d& raw, double temp_c) const {
  const int np = parameter_count();
  if (covariance.rows() != np || covariance.cols() != np)
    return std::numeric_limits<double>::quiet_NaN();
  SparseJacobian jac;
  const Eigen::RowVector3d a = apply_sparse(raw, temp_c, &jac);
  const Eigen::RowVector3d dir = a / a.norm();
  // Σ_a = J·Cov·Jᵀ over the few parameters this reading depends on.
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  for (int x = 0; x < jac.count; ++x)
    for (int y = 0; y < jac.count; ++y)
      s += jac.value[x].transpose() * covariance(jac.index[x], jac.index[y]) * jac.value[y];
  const Eigen::Matrix3d p = Eigen::Matrix3d::Identity() - dir.transpose() * dir;
  // Rounded correlations (the file keeps 5 decimals) may leave a tiny negative variance.
  return std::sqrt(std::max(0.0, (p * s * p).trace()) + 2 * model_sigma_g * model_sigma_g);
}

double Calibration::reading_noise_rad(const Eigen::RowVector3d& raw, double temp_c,
                                      const Eigen::RowVector3d& raw_sigma) const {
  const Eigen::RowVector3d a = apply(raw, temp_c);
  const Eigen::RowVector3d dir = a / a.norm();
  const Eigen::Matrix3d p = Eigen::Matrix3d::Identity() - dir.transpose() * dir;
  double var = 0;
  for (int k = 0; k < 3; ++k) {
    // A step of 1e-4 of the pre-scaled range: the tables are piecewise linear on 1/N_inter.
    const double h = 1e-4 * raw_scale_(k);
    Eigen::RowVector3d plus = raw, minus = raw;
    plus(k) += h;
    minus(k) -= h;
    const Eigen::RowVector3d da = (apply(plus, temp_c) - apply(minus, temp_c)) / (2 * h);
    var += (da * p).squaredNorm() * raw_sigma(k) * raw_sigma(k);
  }
  return std::sqrt(var);
}

}  // namespace plumb::sensor
