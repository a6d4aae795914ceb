#include "mount/solve.h"

#include <Eigen/LU>
#include <cmath>
#include <numbers>

#include "mount/rotation.h"

namespace plumb::mount {
namespace {

// y(τ, δ) = u'·Pt(τ)·X·Pd(δ) and its partial derivatives, written out (the hot path).
struct AxesEval {
  Eigen::RowVector3d p, dp;  // u'·Pt(τ) and its τ-derivative (the hour-axis model)
  Eigen::RowVector3d y, dy_dtau, dy_ddelta;
};

AxesEval evaluate(const Eigen::RowVector3d& u, const Eigen::Matrix3d& X, double st, double ct,
                  double sd, double cd) {
  AxesEval e;
  e.p << u(0) * ct - u(1) * st, u(0) * st + u(1) * ct, u(2);  // u·Pt(τ), Eq. 26
  e.dp << -u(0) * st - u(1) * ct, u(0) * ct - u(1) * st, 0.0;
  const Eigen::RowVector3d w = e.p * X;
  const Eigen::RowVector3d dw = e.dp * X;
  // (x, y, z)·Pd(δ) = (x cδ + z sδ, y, −x sδ + z cδ), Eq. 27.
  e.y << w(0) * cd + w(2) * sd, w(1), -w(0) * sd + w(2) * cd;
  e.dy_dtau << dw(0) * cd + dw(2) * sd, dw(1), -dw(0) * sd + dw(2) * cd;
  e.dy_ddelta << -w(0) * sd + w(2) * cd, 0.0, -w(0) * cd - w(2) * sd;
  return e;
}

AxesEval evaluate(const Eigen::RowVector3d& u, const Eigen::Matrix3d& X, double tau, double delta) {
  return evaluate(u, X, std::sin(tau), std::cos(tau), std::sin(delta), std::cos(delta));
}

// δ (with its sine and cosine) from the unit vector z once τ is known (Eqs. 47-49
// generalised): (z_x, z_z) is (w_x, w_z) turned by δ, w = u'·Pt(τ)·X. For the ideal mount
// w = (cos φ cos τ, ·, sin φ), so xs is d_x of Eq. 48, ys is d_y of Eq. 49 and
// δ = atan2(ys, xs) is Eq. 47.
struct Branch {
  double st, ct, delta, sd, cd;
};
Branch branch_for(const Eigen::RowVector3d& u, const Eigen::Matrix3d& X, double tau,
                  const Eigen::RowVector3d& z) {
  Branch b;
  b.st = std::sin(tau);
  b.ct = std::cos(tau);
  const Eigen::RowVector3d p(u(0) * b.ct - u(1) * b.st, u(0) * b.st + u(1) * b.ct, u(2));
  const Eigen::RowVector3d w = p * X;
  const double ys = w(2) * z(0) - w(0) * z(2), xs = w(0) * z(0) + w(2) * z(2);
  b.delta = std::atan2(ys, xs);
  const double r = std::hypot(xs, ys);
  b.sd = r > 0 ? ys / r : 0.0;
  b.cd = r > 0 ? xs / r : 1.0;
  return b;
}

double angle_distance(double a, double b) { return std::abs(wrap_pi(a - b)); }

}  // namespace

const char* flag_name(Flag flag) {
  switch (flag) {
    case Flag::kOk:
      return "ok";
    case Flag::kAmbiguous:
      return "ambiguous";
    case Flag::kOffStripe:
      return "off-stripe";
    case Flag::kInconsistent:
      return "inconsistent";
    case Flag::kNearPole:
      return "near-pole";
  }
  return "?";
}

Solver::Solver(const MountModel& model, const SolveOptions& options)
    : model_(model), options_(options) {
  sigma_ = options.noise_g > 0 ? options.noise_g : model.noise_g;
  PLUMB_CHECK(sigma_ > 0);
  u_ = vertical_in_mount(model);
  X_ = model.X();
  const Eigen::Matrix3d T = model.T();
  t_inv_ = T.transpose();
  t_col0_ = T.col(0);
  tube_inv_ = model.terms[kTermTF] != 0 ? Eigen::Matrix3d(model.tube_attitude.transpose())
                                        : Eigen::Matrix3d(model.tube_attitude.transpose() * t_inv_);
  hour_inv_ = model.hour_attitude.transpose();
  // w_y(τ) = (u'·Pt(τ)·X)_y = α cos τ + β sin τ + γ.
  alpha_ = u_(0) * X_(0, 1) + u_(1) * X_(1, 1);
  beta_ = u_(0) * X_(1, 1) - u_(1) * X_(0, 1);
  gamma_ = u_(2) * X_(2, 1);
  radius_ = std::hypot(alpha_, beta_);
  theta_ = std::atan2(beta_, alpha_);
  hour_phase_ = std::atan2(u_(1), u_(0));
}

// Eq. 35, a·Aᵀ = −g·G·P: the reading with the sensor's attitude removed (here T and the
// flexure too, so that z = u'·Pt·X·Pd).
Eigen::RowVector3d Solver::tube_to_axes(const Eigen::RowVector3d& tube_g) const {
  const double tf = model_.terms[kTermTF];
  if (tf == 0) return tube_g * tube_inv_;
  // a·Aᵀ = u·F(u) with u the vertical in the optical frame; F is a rotation by |tf| cos h
  // at most, so u ← (a·Aᵀ)·F(u)ᵀ converges by a factor |tf| per step.
  const Eigen::RowVector3d z0 = tube_g * tube_inv_;
  Eigen::RowVector3d u = z0;
  for (int k = 0; k < 4; ++k) u = z0 * flexure_rotation(tf, u / u.norm()).transpose();
  return u * t_inv_;
}

// Eq. 50 generalised: sin h = (z·T)_x, the x component in the optical frame.
double Solver::altitude_from_tube(const Eigen::RowVector3d& tube_g) const {
  const Eigen::RowVector3d z = tube_to_axes(tube_g);
  const double s = z.dot(t_col0_.transpose()) / z.norm();
  return std::asin(std::clamp(s, -1.0, 1.0));
}

Solution Solver::solve(const Eigen::RowVector3d& tube_g, const Eigen::RowVector3d* hour_g,
                       const double* ha_hint_rad, double noise_g) const {
  PLUMB_CHECK(noise_g >= 0);
  const double sigma = noise_g > 0 ? noise_g : sigma_;
  Solution s;
  const Eigen::RowVector3d z = tube_to_axes(tube_g);
  const double zn = z.norm();
  PLUMB_CHECK(zn > 0);
  const Eigen::RowVector3d zu = z / zn;

  // Eq. 45 solved for τ first: the two branches of Eq. 46, cos(τ − θ) = (z_y − γ)/R.
  const double q = (zu(1) - gamma_) / radius_;
  bool off_stripe = false;
  double c = q;
  if (std::abs(q) > 1.0) {
    off_stripe = (std::abs(q) - 1.0) * radius_ > options_.stripe_tolerance_sigma * sigma;
    c = std::clamp(q, -1.0, 1.0);
  }
  const double half = std::acos(c);
  const double tau1 = wrap_pi(theta_ + half), tau2 = wrap_pi(theta_ - half);

  const bool use_hour = hour_g != nullptr && model_.has_hour_sensor;
  Eigen::RowVector3d ch;
  double tau_ref = 0;
  bool have_ref = false;
  if (use_hour) {
    ch = *hour_g * hour_inv_;
    tau_ref = wrap_pi(std::atan2(ch(1), ch(0)) - hour_phase_);
    have_ref = true;
  } else if (ha_hint_rad != nullptr) {
    tau_ref = *ha_hint_rad;
    have_ref = true;
  }
  // Without a reference, the primary branch is the one nearer the meridian (|τ| ≤ π/2).
  double tau = tau1, other = tau2;
  if (have_ref ? angle_distance(tau2, tau_ref) < angle_distance(tau1, tau_ref)
               : std::cos(tau2) > std::cos(tau1)) {
    tau = tau2;
    other = tau1;
  }
  const Branch first = branch_for(u_, X_, tau, zu);
  double delta = first.delta;

  // Refine on the channels used: Gauss-Newton on (τ, δ). For the tube alone the start is
  // already the maximum-likelihood point; one pass gives the residual and the Jacobian.
  const int iterations = use_hour ? options_.max_iterations : 1;
  AxesEval e;
  Eigen::Matrix2d normal;
  for (int it = 0; it < iterations; ++it) {
    e = it == 0 ? evaluate(u_, X_, first.st, first.ct, first.sd, first.cd)
                : evaluate(u_, X_, tau, delta);
    Eigen::Vector2d grad;
    const Eigen::RowVector3d r = z - e.y;
    normal << e.dy_dtau.squaredNorm(), e.dy_dtau.dot(e.dy_ddelta), e.dy_dtau.dot(e.dy_ddelta),
        e.dy_ddelta.squaredNorm();
    grad << e.dy_dtau.dot(r), e.dy_ddelta.dot(r);
    if (use_hour) {
      const Eigen::RowVector3d rh = ch - e.p;
      normal(0, 0) += e.dp.squaredNorm();
      grad(0) += e.dp.dot(rh);
    }
    if (!use_hour) break;
    const Eigen::Vector2d step = normal.inverse() * grad;
    tau = wrap_pi(tau + step(0));
    delta = wrap_pi(delta + step(1));
    if (step.squaredNorm() < 1e-24) break;
  }
  if (use_hour) e = evaluate(u_, X_, tau, delta);
  double rss = (z - e.y).squaredNorm();
  int channels = 3;
  normal << e.dy_dtau.squaredNorm(), e.dy_dtau.dot(e.dy_ddelta), e.dy_dtau.dot(e.dy_ddelta),
      e.dy_ddelta.squaredNorm();
  if (use_hour) {
    rss += (ch - e.p).squaredNorm();
    normal(0, 0) += e.dp.squaredNorm();
    channels = 6;
  }

  s.ha_rad = tau;
  s.dec_rad = delta;
  s.alt_rad = std::asin(std::clamp(e.y.dot(t_col0_.transpose()), -1.0, 1.0));  // Eq. 50
  const double det = normal.determinant();
  if (det > 1e-300) {
    s.covariance = sigma * sigma * normal.inverse();
  } else {
    s.covariance = Eigen::Matrix2d::Identity() * 4.0 * std::numbers::pi * std::numbers::pi;
  }
  const double cd = std::cos(delta);
  s.sigma_rad = std::sqrt(s.covariance(0, 0) * cd * cd + s.covariance(1, 1));
  s.chi2 = rss / (sigma * sigma);
  s.dof = channels - 2;
  s.residual_g = std::sqrt(rss / channels);
  if (!have_ref) {
    s.has_alternative = true;
    s.alt_ha_rad = other;
    s.alt_dec_rad = branch_for(u_, X_, other, zu).delta;
  }

  // The verdict, most serious first.
  const double chi2_limit = use_hour ? options_.chi2_limit_joint : options_.chi2_limit_tube;
  const double branch_gap = angle_distance(tau1, tau2);
  const bool branches_merge = branch_gap < 3.0 * std::sqrt(s.covariance(0, 0));
  if (off_stripe) {
    s.flag = Flag::kOffStripe;
  } else if (s.chi2 > chi2_limit) {
    s.flag = Flag::kInconsistent;
  } else if (!use_hour && !branches_merge &&
             (ha_hint_rad == nullptr ||
              angle_distance(other, *ha_hint_rad) < options_.hint_tolerance_rad)) {
    s.flag = Flag::kAmbiguous;
  } else if (std::abs(cd) < std::sin(options_.near_pole_rad)) {
    s.flag = Flag::kNearPole;
  }
  return s;
}

double bins_white_g(std::initializer_list<BinSpread> bins) {
  PLUMB_CHECK(bins.size() > 0);
  double white2 = 0;
  for (const BinSpread& b : bins) {
    PLUMB_CHECK(b.samples > 0);
    white2 += b.spread_g.squaredNorm() / (3.0 * b.samples);
  }
  return std::sqrt(white2 / static_cast<double>(bins.size()));
}

double reading_noise_g(const MountModel& model, std::initializer_list<BinSpread> bins) {
  return std::hypot(bins_white_g(bins), model.noise_g);
}

Solution solve(const MountModel& model, const Eigen::RowVector3d& tube_g,
               const Eigen::RowVector3d* hour_g, const double* ha_hint_rad,
               const SolveOptions& options) {
  return Solver(model, options).solve(tube_g, hour_g, ha_hint_rad);
}

}  // namespace plumb::mount
