// The accelerometer calibration: the model that turns a raw reading into a unit vector.
//
// A Calibration maps one raw three-axis reading (in any units: g at a nominal scale, or ADC
// counts; at rest its true value obeys x² + y² + z² = g0², Eq. 1) and the sensor temperature to
// the specific force in units of local gravity, so that a static reading has |a| = 1
// (Mészáros et al. 2014, Sec. 3, Eq. 2). It is produced by
// sensor::fit_calibration (sensor/fit.h), stored as versioned JSON (docs/formats.md,
// "Calibration file") and applied by the DAQ, the pointing fit and `plumb apply`:
//
//   Result<Calibration> cal = parse_calibration_json(text);
//   Eigen::RowVector3d a = cal->apply(raw, temp_c);   // fast, no allocation
//
// The model, in the order it is evaluated (docs/calibration.md has the mathematics):
//   1. fixed pre-scaling u_k = (r_k - raw_offset_k) / raw_scale_k (from the closed-form
//      ellipsoid start, one scale for all axes; brings any units to about ±1);
//   2. the affine step of Eq. 3, v = u + u·A + d with A symmetric (the symmetry fixes the global
//      rotation that spherical constraints cannot see);
//   3. per-axis piecewise-linear tables of Eqs. 8–12 over [-1, 1] with 2·N_inter intervals
//      (Eq. 8, Eq. 9, Eq. 10 for x, y, z; L and R of Eq. 11 and Eq. 12), either after the affine
//      step (the paper's order, TableOrder::kAfterAffine) or on each pre-scaled raw channel
//      before it (TableOrder::kBeforeAffine);
//   4. the thermal term, linear in T − T0 (Eq. 17 generalised): w + (T − T0)·(w·Ȧ + ḋ);
//   5. the local-gravity ratio g_cal / g_use (Eq. 18) when applied at another site.
// Each step is linear in its own parameters, x' = x + Σ p_i f_i(r): the form of Eqs. 4–6
// (Eq. 4, Eq. 5, Eq. 6), which the fit's Eq. 7 linearises (sensor/fit.h).
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace plumb::sensor {

// The accelerometer part a calibration or a readings file belongs to (docs/formats.md, "The
// sensor type"). kUnknown: not recorded (calibration files and readings written before plumb
// recorded it, the paper's recordings, the simulator's non-datasheet designs); it matches any.
enum class SensorType { kUnknown, kMma8453q, kMma8451q, kAdxl355 };
// "unknown", "mma8453q", "mma8451q", "adxl355": the names in files and on the command line.
const char* sensor_type_name(SensorType type);
// The type of a name (exact, lower case); nullopt for any other text.
std::optional<SensorType> parse_sensor_type(std::string_view name);
// Whether a calibration for `calibrated` may be applied to readings of `data`: the same type, or
// either one unknown.
bool sensor_types_match(SensorType calibrated, SensorType data);
// The type a readings CSV declares in a comment line "# sensor: NAME" before its header; kUnknown
// without one. kInvalidInput naming the line for an unknown NAME or two different declarations.
// (A pure function of the text, so that every reader takes it from the same rule.)
Result<SensorType> readings_sensor_type(std::string_view csv_text);

enum class TableOrder {
  kAfterAffine,   // tables act on the affine output (paper, Sec. 3.1.2)
  kBeforeAffine,  // tables act on each pre-scaled raw channel, then the affine step
};
const char* table_order_name(TableOrder order);

// Where a calibration was made or is used; latitude in radians (north positive), height above
// the WGS-84 ellipsoid in metres.
struct Site {
  double latitude_rad = 0;
  double height_m = 0;
};

// Statistics of the fit that produced a calibration (informational; not needed to apply it).
struct FitStats {
  struct Stage {
    std::string name;  // "raw", "ellipsoid", "affine", "tables", "final"
    double rms_g = 0;  // RMS of |a| - 1 over the points used, in g
    int parameters = 0;
  };
  int points_total = 0;
  int points_used = 0;
  int points_rejected_outlier = 0;
  int points_rejected_moving = 0;
  int points_restored_moving = 0;  // flagged as moving, kept (docs/calibration.md, "Moving bins")
  // The moving-bin cut: variance ratio (bin spread² over the static spread², mean over axes)
  // above which a bin of the typical size counted as moving; 0 = no cut was made.
  double moving_variance_ratio_limit = 0;
  int circle_points_used = 0;
  std::vector<int> circle_runs_rejected;
  std::vector<Stage> stages;
  double noise_floor_g = 0;   // RMS radial standard error of the points (0: not reported)
  double residual_rms_g = 0;  // final RMS of |a| - 1 over the sphere points used
  double planar_rms_g = 0;    // final RMS of the planar residuals (0: no circles)
  int iterations = 0;
  double reduced_chi2 = 0;
  double predicted_angle_rms_rad = 0;  // 1σ error of a calibrated direction from the fit
  double predicted_angle_max_rad = 0;  // covariance, RMS and max over the points used
  // The noise model (docs/calibration.md, "The noise model"): the variance of a reading's error
  // per axis is noise_scale² · (declared σ)² + model_sigma_g², both estimated from the fit.
  double declared_ratio = 0;  // RMS residual ÷ declared noise (dof-corrected); 0: none declared
  double noise_scale = 1;     // κ: the factor on the declared noise
  double model_sigma_g = 0;   // σ_model, g per axis: what the declared noise does not explain
  double wander_sigma_g = 0;  // the part of it correlated in time, not direction (not in cal)
  std::string diagnosis;      // one sentence on residual ÷ noise
  // Model selection (docs/calibration.md, "Model selection"): each candidate tried.
  struct Candidate {
    int n_inter = 0;
    double smoothness = 0;     // FitOptions::smoothness of the candidate
    double heldout_rms_g = 0;  // held-out RMS of |a| − 1
    double heldout_chi2 = 0;   // held-out χ²/row under the noise model (sphere and planar rows)
  };
  std::vector<Candidate> validation;
  double smoothness = 0;          // the chosen FitOptions::smoothness (0: no tables)
  double smoothness_sigma_g = 0;  // σ of a second difference of the tables at the chosen grid
  std::string selection;          // why this N_inter and smoothness, one sentence
  std::string order_choice;       // how the table order was chosen
};

class Calibration {
 public:
  // Version 2 adds the parameter correlations, version 3 the model error model_sigma_g
  // (docs/formats.md); older files still load.
  static constexpr int kFormatVersion = 3;
  static constexpr int kOldestFormatVersion = 1;

  // Identity calibration (raw readings already in g and perfect).
  Calibration();

  // Calibrated specific force in units of local gravity (|a| = 1 at rest). raw in the units the
  // calibration was fitted in; temp_c in °C (ignored when the calibration has no thermal term;
  // pass the calibration temperature t0_c() when unknown). Thread-safe, allocation-free.
  Eigen::RowVector3d apply(const Eigen::RowVector3d& raw, double temp_c) const;

  // The same as apply() with its Jacobian with respect to the parameter vector of layout():
  // row k of *jac is d a_k / d p (dense, 3 × parameter_count()): the functions f_i of Eqs. 4–6
  // (Eq. 4, Eq. 5, Eq. 6) at this reading. Used by the fit (the gradient of Eq. 7's residual
  // |a|² − 1) and the tests.
  Eigen::RowVector3d apply_with_jacobian(const Eigen::RowVector3d& raw, double temp_c,
                                         Eigen::MatrixXd* jac) const;

  // The same Jacobian in sparse form (at most kMaxJacobianEntries non-zero columns): entry i
  // says d a / d p[index[i]] = value[i]. This is what the fit uses.
  static constexpr int kMaxJacobianEntries = 24;
  struct SparseJacobian {
    int count = 0;
    std::array<int, kMaxJacobianEntries> index;
    std::array<Eigen::RowVector3d, kMaxJacobianEntries> value;
  };
  Eigen::RowVector3d apply_sparse(const Eigen::RowVector3d& raw, double temp_c,
                                  SparseJacobian* jac) const;

  // --- the parameter vector (fit order): A (6: xx yy zz xy xz yz), d (3), tables
  // (3 × (2N+1), x then y then z, index m = -N..N), thermal Ȧ (6) and ḋ (3) if thermal.
  int parameter_count() const;
  Eigen::VectorXd parameters() const;
  void set_parameters(const Eigen::VectorXd& p);
  int table_offset() const { return 9; }
  int thermal_offset() const { return 9 + 3 * table_size(); }
  int table_size() const { return n_inter_ > 0 ? 2 * n_inter_ + 1 : 0; }
  // Names of the parameters, e.g. "A_xx", "d_y", "C_x[-3]", "dA_xy/dT".
  std::vector<std::string> parameter_names() const;

  // --- structure
  // Pre-scaling u = (raw − offset) / scale, per axis.
  void set_prescale(const Eigen::RowVector3d& offset, const Eigen::RowVector3d& scale);
  const Eigen::RowVector3d& raw_offset() const { return raw_offset_; }
  const Eigen::RowVector3d& raw_scale() const { return raw_scale_; }
  // Sets N_inter (0: no tables) and resets the tables to zero.
  void set_tables(int n_inter, TableOrder order);
  int n_inter() const { return n_inter_; }
  TableOrder order() const { return order_; }
  const std::array<std::vector<double>, 3>& tables() const { return table_; }
  // Enables the thermal term with reference temperature t0_c (°C); parameters zero.
  void set_thermal(bool enabled, double t0_c);
  bool thermal() const { return thermal_; }
  double t0_c() const { return t0_c_; }
  const Eigen::Matrix3d& affine_matrix() const { return A_; }  // symmetric, dimensionless
  const Eigen::RowVector3d& affine_offset() const { return d_; }
  const Eigen::Matrix3d& thermal_matrix() const { return dA_; }  // per K
  const Eigen::RowVector3d& thermal_offset_per_k() const { return dd_; }

  // --- local gravity (Sec. 3.3.3)
  void set_calibration_site(std::optional<Site> site);
  const std::optional<Site>& calibration_site() const { return cal_site_; }
  // A copy that reads in units of local gravity at `use`: outputs are scaled by
  // g(calibration site) / g(use) (Eq. 18 to first order in height; gravity.h), so that Eq. 2
  // holds at `use`. Needs a calibration site (kInvalidInput otherwise).
  Result<Calibration> relocated(const Site& use) const;
  double gravity_scale() const { return gravity_scale_; }

  // --- uncertainties (1σ per parameter, same layout as parameters(); empty if unknown)
  Eigen::VectorXd sigma;
  // Covariance of parameters(): parameter_count() square, symmetric, units of the parameters
  // squared; empty if unknown (a version-1 file). The fit's (JᵀWJ + priors)⁻¹·χ²/dof.
  Eigen::MatrixXd covariance;
  FitStats stats;
  // The calibration's model error, g per axis (FitStats::model_sigma_g): the error that the
  // fitted model leaves at every reading beyond its parameters' uncertainty. 0 if none.
  double model_sigma_g = 0;
  // The part the readings it was fitted to came from (file key "sensor"; absent in older
  // files: kUnknown). Not used by apply(): the programs check it against their data's.
  SensorType sensor = SensorType::kUnknown;

  // --- the covered region (file key "covered"; absent in older files and rig calibrations:
  // everything is covered). A calibration made where the sensor never sees the whole sphere
  // (on an equatorial mount the tube sensor's reading along the declination axis stays within
  // ±cos φ, and along the optical axis above the sine of the lowest altitude;
  // docs/calibration.md, "Self-calibration on the mount") records where its readings were:
  //   - per axis, the interval [lo, hi] of the table input (table_input()) they spanned:
  //     apply() holds each table at its value at the interval's edge instead of extrapolating;
  //   - bands: unit axes in the calibrated frame with the interval of a·axis/|a| they spanned.
  // covers() says whether a reading lies inside all of them.
  using Interval = std::array<double, 2>;
  struct Band {
    Eigen::RowVector3d axis = Eigen::RowVector3d::UnitX();  // unit, calibrated frame
    Interval range{-1, 1};                                  // of a·axis/|a|
  };
  void set_covered(std::optional<std::array<Interval, 3>> table_input, std::vector<Band> bands);
  const std::optional<std::array<Interval, 3>>& covered() const { return covered_; }
  const std::vector<Band>& covered_bands() const { return bands_; }
  // The table input of a reading per axis (dimensionless, about ±1 at rest): the pre-scaled
  // channel u = (raw − offset)/scale for TableOrder::kBeforeAffine or without tables, the
  // affine output v = u + u·A + d (Eq. 3) for kAfterAffine.
  Eigen::RowVector3d table_input(const Eigen::RowVector3d& raw) const;
  // Whether the reading lies inside the covered region (true when none is recorded). Cheap:
  // the table input and, with bands, one apply(); allocation-free.
  bool covers(const Eigen::RowVector3d& raw, double temp_c) const;

  // 1σ angular error of the calibrated direction of one reading that the calibration's own
  // uncertainty causes (the reading's noise is not included), radians:
  // √(tr(P·J·Cov·Jᵀ·P) + 2·model_sigma_g²), J = ∂a/∂p at this reading, P = I − âᵀâ (the part
  // perpendicular to the direction â = a/|a|; the model error has two such components).
  // docs/calibration.md, "Uncertainties". NaN without a covariance.
  double direction_sigma_rad(const Eigen::RowVector3d& raw, double temp_c) const;
  // 1σ angular error of the calibrated direction that the reading's own noise causes, radians:
  // raw_sigma, the standard error of each raw axis (raw units, e.g. sx/√n of a bin), carried
  // through ∂a/∂raw (central differences) and projected perpendicular to the direction.
  double reading_noise_rad(const Eigen::RowVector3d& raw, double temp_c,
                           const Eigen::RowVector3d& raw_sigma) const;

 private:
  double table_value(int axis, double t, double* slope, int* left, double* frac) const;

  Eigen::RowVector3d raw_offset_;
  Eigen::RowVector3d raw_scale_;
  Eigen::Matrix3d A_;
  Eigen::RowVector3d d_;
  int n_inter_ = 0;
  TableOrder order_ = TableOrder::kAfterAffine;
  std::array<std::vector<double>, 3> table_;
  bool thermal_ = false;
  double t0_c_ = 20;
  Eigen::Matrix3d dA_;
  Eigen::RowVector3d dd_;
  std::optional<Site> cal_site_;
  double gravity_scale_ = 1;
  std::optional<std::array<Interval, 3>> covered_;
  std::vector<Band> bands_;
};

// The calibration file (docs/formats.md): versioned JSON text.
std::string calibration_to_json(const Calibration& cal);
// kInvalidInput with "byte N: ..." or the offending key on malformed or inconsistent input.
Result<Calibration> parse_calibration_json(std::string_view text);

}  // namespace plumb::sensor
