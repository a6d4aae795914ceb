#include "mount/fit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/units.h"
#include "mount/rotation.h"
#include "sim/telescope.h"

namespace plumb::mount {
namespace {

using plumb::units::kArcmin;
using plumb::units::kDeg;
using plumb::units::kPi;

std::vector<Observation> observe(sim::Telescope& scope, int count, uint64_t seed, bool hour) {
  sim::Rng rng(seed);
  return sim::random_observations(scope, rng, count, 20 * kDeg, hour);
}

const ParameterEstimate* find(const FitResult& f, const std::string& name) {
  for (const ParameterEstimate& e : f.free)
    if (e.name == name) return &e;
  return nullptr;
}

// The paper's terms (Eqs. 39-44) within 3 predicted σ of the fit, each σ below `max_sigma`.
void expect_paper_terms(const FitResult& f, double max_sigma) {
  const struct {
    const char* name;
    double truth;
  } terms[] = {{"a", -0.00091}, {"b", 0.00019}, {"d", -0.00011}};
  for (const auto& t : terms) {
    const ParameterEstimate* e = find(f, t.name);
    ASSERT_TRUE(e) << t.name;
    EXPECT_LT(std::abs(e->value - t.truth), 3 * e->sigma) << t.name << " " << e->value;
    EXPECT_LT(e->sigma, max_sigma) << t.name;
  }
  ASSERT_TRUE(f.has_reference_view);
  EXPECT_LT(std::abs(f.e_prime - 0.00975), 3 * f.e_prime_sigma) << f.e_prime;
  EXPECT_LT(std::abs(f.g - 0.00082), 3 * f.g_sigma) << f.g;
  EXPECT_LT(std::abs(f.i + 0.00070), 3 * f.i_sigma) << f.i;
}

Eigen::Matrix3d eq34() {
  Eigen::Matrix3d A;
  A << 0.6307, -0.7759, -0.0135, -0.3365, -0.2577, -0.9057, 0.6993, 0.5758, -0.4237;
  return nearest_rotation(A);
}

// The golden check of the brief: synthetic observations from the paper's numbers (φ = 47.9°,
// Eq. 34 orthonormalised, Eqs. 39-44, 23 positions, noise 2.5e-4) give back those terms.
// The attitude A is estimated from the data; the paper's e′, g, i are T·A expressed against
// the nominal Eq. 34 attitude.
TEST(Fit, PaperGoldenCheckTubeOnly) {
  sim::TelescopeConfig cfg = sim::paper_telescope();
  sim::Telescope scope(cfg, 2014);
  const std::vector<Observation> obs = observe(scope, 23, 7, false);
  FitOptions opt;
  opt.latitude_rad = cfg.truth.latitude_rad;
  opt.reference_attitude = eq34();
  Result<FitResult> r = fit_pointing(obs, opt);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const FitResult& f = r.value();
  // Residual near the noise (23·3 channels, 6 parameters).
  EXPECT_NEAR(f.noise_g, 2.5e-4, 0.25 * 2.5e-4);
  // Free: A (3), b, a, d.
  ASSERT_EQ(f.free.size(), 6u);
  for (const char* name : {"A.x", "A.y", "A.z", "a", "b", "d"}) EXPECT_TRUE(find(f, name)) << name;
  expect_paper_terms(f, 5e-4);
  // The model found reproduces the truth's readings anywhere to the noise level.
  for (double tau : {-1.0, 0.2, 1.4})
    for (double delta : {-0.2, 0.6, 2.0})
      EXPECT_LT((tube_reading(f.model, tau, delta) - scope.true_tube_gravity(tau, delta)).norm(),
                6e-4);
}

TEST(Fit, PaperProcedureWithKnownAttitudeFitsTheSixTerms) {
  sim::TelescopeConfig cfg = sim::paper_telescope();
  sim::Telescope scope(cfg, 99);
  const std::vector<Observation> obs = observe(scope, 23, 8, false);
  FitOptions opt;
  opt.latitude_rad = cfg.truth.latitude_rad;
  opt.fixed_tube_attitude = eq34();
  Result<FitResult> r = fit_pointing(obs, opt);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const FitResult& f = r.value();
  ASSERT_EQ(f.free.size(), 6u);  // b, a, d, e, g, i: the paper's six (c′ dropped, e′ as e)
  const struct {
    const char* name;
    double truth;
  } terms[] = {{"a", -0.00091}, {"b", 0.00019}, {"d", -0.00011},
               {"e", 0.00975},  {"g", 0.00082}, {"i", -0.00070}};
  for (const auto& t : terms) {
    const ParameterEstimate* e = find(f, t.name);
    ASSERT_TRUE(e) << t.name;
    EXPECT_LT(std::abs(e->value - t.truth), 3 * e->sigma) << t.name << " " << e->value;
  }
  EXPECT_NEAR(f.noise_g, 2.5e-4, 0.25 * 2.5e-4);
}

TEST(Fit, UnobservableCombinationsAreFoundAndNamed) {
  sim::TelescopeConfig cfg = sim::paper_telescope();
  sim::Telescope scope(cfg, 5);
  const std::vector<Observation> obs = observe(scope, 30, 9, true);
  FitOptions opt;
  opt.latitude_rad = cfg.truth.latitude_rad;
  Result<FitResult> r = fit_pointing(obs, opt);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const FitResult& f = r.value();
  // 15 candidates (9 terms, 3 + 3 attitude angles); 9 observable: A, A1, b, a, d.
  EXPECT_EQ(f.free.size(), 9u);
  EXPECT_EQ(f.null_space_dimension, 6);
  ASSERT_EQ(f.unobservable.size(), 6u);
  bool vertical = false;
  for (const Unobservable& u : f.unobservable) {
    if (u.parameter == "c") {
      vertical = u.why.find("local vertical") != std::string::npos;
      // c ≡ −cot φ · a ... plus an A1 rotation (the hour sensor turns with c).
      EXPECT_NE(u.equals.find("a"), std::string::npos) << u.equals;
    }
  }
  EXPECT_TRUE(vertical);
  for (const char* name : {"a", "b", "d"}) {
    const ParameterEstimate* e = find(f, name);
    ASSERT_TRUE(e);
    EXPECT_LT(std::abs(e->value - cfg.truth.terms[term_from_letter(name)]), 3 * e->sigma) << name;
  }
  // Correlations are a valid correlation matrix.
  for (int k = 0; k < f.correlation.rows(); ++k) EXPECT_NEAR(f.correlation(k, k), 1.0, 1e-12);
  EXPECT_LE(f.correlation.cwiseAbs().maxCoeff(), 1.0 + 1e-12);
}

TEST(Fit, OutliersAreFlagged) {
  sim::Telescope scope(sim::paper_telescope(), 6);
  std::vector<Observation> obs = observe(scope, 25, 10, false);
  obs[4].tube_g = (obs[4].tube_g + Eigen::RowVector3d(0, 3e-3, 0)).normalized();
  FitOptions opt;
  opt.latitude_rad = scope.config().truth.latitude_rad;
  for (bool reject : {true, false}) {
    opt.reject_outliers = reject;
    Result<FitResult> r = fit_pointing(obs, opt);
    ASSERT_TRUE(r.ok());
    int flagged = 0;
    for (size_t k = 0; k < obs.size(); ++k) flagged += r->residuals[k].outlier;
    EXPECT_TRUE(r->residuals[4].outlier) << reject;
    EXPECT_GT(r->residuals[4].chi2, opt.outlier_chi2) << reject;
    EXPECT_EQ(flagged, 1) << reject;
    // Left out only when asked; then the fit has one observation less.
    EXPECT_EQ(r->excluded, reject ? std::vector<int>{4} : std::vector<int>{}) << reject;
    EXPECT_EQ(r->model.fit.observations, reject ? 24 : 25);
    EXPECT_EQ(r->channels, reject ? 72 : 75);
  }
}

// Three gross errors among the paper's 23 references, of the kinds met at a telescope: a
// reading taken 1.5° away from where the reference says (an encoder glitch), a sensor knocked
// by 20′, a misidentified star 0.8° off in declination. The truth is the simulator's
// kinematics (sim::telescope_frames), not the fitted equations. The fit must leave out exactly
// those three; its answer must be the least-squares fit of the 20 good references alone
// (parameters and uncertainties), and recover the paper's terms within 3 of its predicted σ.
TEST(Fit, GrossOutliersAreLeftOutAndTheRefitRecoversTheTerms) {
  const sim::TelescopeConfig cfg = sim::paper_telescope();
  sim::Telescope scope(cfg, 2014);
  std::vector<Observation> obs = observe(scope, 23, 7, false);
  const std::vector<Observation> clean = obs;
  obs[2].tube_g = scope.read(obs[2].tau_rad + 1.5 * kDeg, obs[2].delta_rad).tube_g;
  obs[9].tube_g = obs[9].tube_g * exp_so3(20 * kArcmin * Eigen::Vector3d(0.6, 0.0, 0.8));
  obs[17].delta_rad += 0.8 * kDeg;
  const std::vector<int> bad = {2, 9, 17};

  FitOptions opt;
  opt.latitude_rad = cfg.truth.latitude_rad;
  opt.reference_attitude = eq34();
  for (FitOptions::Loss loss :
       {FitOptions::Loss::kCauchy, FitOptions::Loss::kHuber, FitOptions::Loss::kNone}) {
    opt.loss = loss;
    SCOPED_TRACE(static_cast<int>(loss));
    Result<FitResult> r = fit_pointing(obs, opt);
    ASSERT_TRUE(r.ok()) << r.status().message();
    const FitResult& f = r.value();
    EXPECT_EQ(f.excluded, bad);
    for (size_t k = 0; k < obs.size(); ++k)
      EXPECT_EQ(f.residuals[k].outlier, std::count(bad.begin(), bad.end(), k) == 1) << k;
    EXPECT_EQ(f.model.fit.observations, 20);
    EXPECT_NEAR(f.noise_g, 2.5e-4, 0.25 * 2.5e-4);

    // The same as fitting the good references alone.
    std::vector<Observation> good;
    for (size_t k = 0; k < clean.size(); ++k)
      if (std::count(bad.begin(), bad.end(), k) == 0) good.push_back(clean[k]);
    Result<FitResult> g = fit_pointing(good, opt);
    ASSERT_TRUE(g.ok());
    EXPECT_TRUE(g->excluded.empty());
    ASSERT_EQ(g->free.size(), f.free.size());
    for (size_t j = 0; j < f.free.size(); ++j) {
      EXPECT_EQ(f.free[j].name, g->free[j].name);
      EXPECT_NEAR(f.free[j].value, g->free[j].value, 1e-10) << f.free[j].name;
      EXPECT_NEAR(f.free[j].sigma, g->free[j].sigma, 1e-6 * g->free[j].sigma) << f.free[j].name;
    }
    EXPECT_NEAR(f.noise_g, g->noise_g, 1e-9 * g->noise_g);
    EXPECT_NEAR(f.bic, g->bic, 1e-6);

    // The truth, Eqs. 39-44, within 3 predicted σ.
    expect_paper_terms(f, std::numeric_limits<double>::infinity());
  }

  // Without rejection the three spoil the fit: the noise estimate is several times the truth
  // and the residuals flag them, but the terms carry their error.
  opt.reject_outliers = false;
  Result<FitResult> r = fit_pointing(obs, opt);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->excluded.empty());
  EXPECT_GT(r->noise_g, 4 * 2.5e-4);
}

// Seven of 23 references wrong by 1-3°: least squares alone is pulled so far that its
// residuals hide them all (masking), which is why the search starts from a robust fit.
TEST(Fit, ARobustStartFindsOutliersThatLeastSquaresHides) {
  const sim::TelescopeConfig cfg = sim::paper_telescope();
  sim::Telescope scope(cfg, 33);
  std::vector<Observation> obs = observe(scope, 23, 34, false);
  sim::Rng rng(35);
  const std::vector<int> bad = {1, 4, 8, 12, 15, 18, 20};
  for (int k : bad) {
    const Eigen::Vector3d axis(rng.normal(), rng.normal(), rng.normal());
    obs[k].tube_g = obs[k].tube_g * exp_so3(rng.uniform(1, 3) * kDeg * axis.normalized());
  }
  FitOptions opt;
  opt.latitude_rad = cfg.truth.latitude_rad;
  for (FitOptions::Loss loss : {FitOptions::Loss::kCauchy, FitOptions::Loss::kHuber}) {
    opt.loss = loss;
    Result<FitResult> r = fit_pointing(obs, opt);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->excluded, bad);
    EXPECT_NEAR(r->noise_g, 2.5e-4, 0.3 * 2.5e-4);
    for (const char* name : {"a", "b", "d"}) {
      const ParameterEstimate* e = find(r.value(), name);
      ASSERT_TRUE(e);
      EXPECT_LT(std::abs(e->value - cfg.truth.terms[term_from_letter(name)]), 3 * e->sigma) << name;
    }
  }
  opt.loss = FitOptions::Loss::kNone;
  Result<FitResult> clipped = fit_pointing(obs, opt);
  ASSERT_TRUE(clipped.ok());
  EXPECT_TRUE(clipped->excluded.empty());
  EXPECT_GT(clipped->noise_g, 10 * 2.5e-4);
}

// Readings without noise from the simulator's own kinematics: the fitted model reproduces them
// to rounding and gives back the true terms and attitudes exactly. A check of the templated
// model that the fit differentiates (fit.cc) against a second derivation of the physics.
TEST(Fit, NoiselessReferencesGiveTheTruthToRounding) {
  sim::TelescopeConfig cfg = sim::paper_telescope();
  cfg.tube_noise_g = cfg.hour_noise_g = 0;
  sim::Telescope scope(cfg, 1);
  const std::vector<Observation> obs = observe(scope, 30, 2, true);
  FitOptions opt;
  opt.latitude_rad = cfg.truth.latitude_rad;
  opt.reject_outliers = false;  // χ² of rounding errors against a noise of rounding errors
  Result<FitResult> r = fit_pointing(obs, opt);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const FitResult& f = r.value();
  EXPECT_LT(f.rms_g, 1e-13);
  for (const char* name : {"a", "b", "d"}) {
    const ParameterEstimate* e = find(f, name);
    ASSERT_TRUE(e);
    EXPECT_NEAR(e->value, cfg.truth.terms[term_from_letter(name)], 1e-11) << name;
  }
  // T enters only as T·A; A1 is seen directly.
  EXPECT_LT((f.model.T() * f.model.tube_attitude - cfg.truth.T() * cfg.truth.tube_attitude)
                .cwiseAbs()
                .maxCoeff(),
            1e-11);
  EXPECT_LT((f.model.hour_attitude - cfg.truth.hour_attitude).cwiseAbs().maxCoeff(), 1e-11);
}

// With the tube flexure term, the fit differentiates F = exp(tf · ex × u) too (F depends on the
// parameters through u): noiseless readings give tf back exactly. T is the identity here: with
// F between T and A, g, h, i are no longer absorbed exactly by A (to second order, tf·|T − I|,
// 3e-6 g for the paper's T), but the gauge fixes them at 0 from their first-order columns.
TEST(Fit, NoiselessFlexureIsRecovered) {
  sim::TelescopeConfig cfg = sim::paper_telescope();
  cfg.tube_noise_g = cfg.hour_noise_g = 0;
  cfg.truth.terms[kTermTF] = 2e-3;
  cfg.truth.terms[kTermG] = cfg.truth.terms[kTermH] = cfg.truth.terms[kTermI] = 0;
  sim::Telescope scope(cfg, 3);
  const std::vector<Observation> obs = observe(scope, 30, 4, true);
  FitOptions opt;
  opt.latitude_rad = cfg.truth.latitude_rad;
  opt.candidate[kTermTF] = true;
  opt.reject_outliers = false;
  Result<FitResult> r = fit_pointing(obs, opt);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_LT(r->rms_g, 1e-13);
  const ParameterEstimate* e = find(r.value(), "tf");
  ASSERT_TRUE(e);
  EXPECT_NEAR(e->value, 2e-3, 1e-11);
}

TEST(Fit, BicTellsWhetherTubeFlexureIsSupported) {
  for (double tf : {0.0, 2e-3}) {
    sim::TelescopeConfig cfg = sim::paper_telescope();
    cfg.truth.terms[kTermTF] = tf;
    sim::Telescope scope(cfg, 12);
    const std::vector<Observation> obs = observe(scope, 40, 13, false);
    FitOptions opt;
    opt.latitude_rad = cfg.truth.latitude_rad;
    Result<FitResult> without = fit_pointing(obs, opt);
    opt.candidate[kTermTF] = true;
    Result<FitResult> with = fit_pointing(obs, opt);
    ASSERT_TRUE(without.ok() && with.ok());
    if (tf == 0) {
      EXPECT_GT(with->bic, without->bic);
    } else {
      EXPECT_LT(with->bic, without->bic - 10);
      const ParameterEstimate* e = find(with.value(), "tf");
      ASSERT_TRUE(e);
      EXPECT_LT(std::abs(e->value - tf), 3 * e->sigma);
    }
  }
}

TEST(Fit, BadInputIsRefused) {
  FitOptions opt;
  opt.latitude_rad = 0.8;
  std::vector<Observation> obs(2);
  EXPECT_EQ(fit_pointing(obs, opt).status().code(), StatusCode::kInsufficientData);
  sim::Telescope scope(sim::paper_telescope(), 6);
  obs = observe(scope, 10, 1, false);
  obs[3].tube_g *= 100;  // raw counts given as calibrated readings
  Result<FitResult> r = fit_pointing(obs, opt);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(r.status().message().find("observation 4"), std::string::npos);
  // All references at one position: one direction of gravity only.
  obs = observe(scope, 10, 1, false);
  for (Observation& o : obs) {
    o.tau_rad = 0.3;
    o.delta_rad = 0.4;
    o.tube_g = scope.read(0.3, 0.4).tube_g;
  }
  EXPECT_EQ(fit_pointing(obs, opt).status().code(), StatusCode::kInsufficientData);
}

}  // namespace
}  // namespace plumb::mount
