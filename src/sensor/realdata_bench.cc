// Real recordings: plumb's calibration against a plain 9-parameter ellipsoid, k-fold held out
// (make bench; docs/calibration.md, "Real recordings").
//
// For every recording, the static poses (bin means, or the static intervals that
// find_static_intervals cuts from a stream) are split into 5 interleaved folds (pose i in
// fold i mod 5). Each fold is held out in turn; plumb calibrate's default fit and the
// closed-form unweighted ellipsoid (fit_ellipsoid, 9 parameters) are fitted on the other four,
// and the held-out RMS of |a| − 1 over all folds is reported for both. The bench fails when
// plumb is worse than the ellipsoid on any recording by more than the comparison resolves:
// the paired difference of the squared held-out residuals beyond 2 standard errors.
//
// Recordings: ../shared/data/xsens-static (always), and every CSV under the directories given
// on the command line (for instance a folder of public recordings): `t,x,y,z` is a stream,
// `x,y,z[,sx,sy,sz,n]` are poses. The CSVs of one folder whose poses are fewer than 15 each are
// also pooled into one recording. PLUMB_BENCH_VERBOSE=1 prints each fold;
// PLUMB_BENCH_NO_MOVING=1 turns the moving-bin cut off (to see what it does).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "io/csv.h"
#include "sensor/fit.h"
#include "sensor/static_intervals.h"

namespace {

namespace fs = std::filesystem;
using plumb::sensor::FitInput;
using plumb::sensor::FitOptions;
using plumb::sensor::Reading;

struct Recording {
  std::string name;
  std::vector<Reading> poses;
  std::string note;
};

// Reads one CSV as poses; empty with a note on failure.
Recording read_recording(const fs::path& path) {
  Recording rec;
  rec.name = path.parent_path().filename().string() + "/" + path.filename().string();
  plumb::io::CsvTable t;
  try {
    t = plumb::io::read_csv(path.string());
  } catch (const std::exception& e) {
    rec.note = e.what();
    return rec;
  }
  const auto cx = t.find("x"), cy = t.find("y"), cz = t.find("z");
  if (!cx || !cy || !cz) {
    rec.note = "no x,y,z columns";
    return rec;
  }
  if (auto ct = t.find("t")) {
    plumb::sensor::Stream s;
    for (size_t r = 0; r < t.rows(); ++r) {
      s.t_s.push_back(t.number(r, *ct));
      s.raw.push_back({t.number(r, *cx), t.number(r, *cy), t.number(r, *cz)});
    }
    auto iv = plumb::sensor::find_static_intervals(s, {});
    if (!iv.ok()) {
      rec.note = iv.status().message();
      return rec;
    }
    for (const auto& i : iv.value()) rec.poses.push_back(i.reading);
    rec.note = "stream, " + std::to_string(iv->size()) + " static intervals";
    return rec;
  }
  const auto sx = t.find("sx"), sy = t.find("sy"), sz = t.find("sz"), cn = t.find("n");
  for (size_t r = 0; r < t.rows(); ++r) {
    const Eigen::RowVector3d raw(t.number(r, *cx), t.number(r, *cy), t.number(r, *cz));
    if (sx && sy && sz) {
      const Eigen::RowVector3d s(t.number(r, *sx), t.number(r, *sy), t.number(r, *sz));
      const int n = cn ? static_cast<int>(t.number(r, *cn)) : 1;
      Reading g = plumb::sensor::bin_reading(raw, s, std::max(1, n));
      if (!cn) g.samples = 0;
      rec.poses.push_back(g);
    } else {
      Reading g;
      g.raw = raw;
      rec.poses.push_back(g);
    }
  }
  rec.note = std::string("poses") + (sx ? " with spreads" : ", no spreads");
  return rec;
}

// plumb's predicted variance of |a| − 1 for a reading with declared spreads that it did not fit:
// the reading's declared noise through the noise model (κ), the model error, and the calibration's
// own uncertainty (J·Cov·Jᵀ along the direction).
double radial_variance(const plumb::sensor::Calibration& cal, const Reading& r) {
  plumb::sensor::Calibration::SparseJacobian jac;
  const Eigen::RowVector3d a = cal.apply_sparse(r.raw, cal.t0_c(), &jac);
  const Eigen::RowVector3d dir = a.normalized();
  double param = 0;
  if (cal.covariance.rows() == cal.parameter_count())
    for (int x = 0; x < jac.count; ++x)
      for (int y = 0; y < jac.count; ++y)
        param += dir.dot(jac.value[x]) * cal.covariance(jac.index[x], jac.index[y]) *
                 dir.dot(jac.value[y]);
  const Eigen::RowVector3d sig = r.sigma.cwiseQuotient(cal.raw_scale());
  const double kappa = cal.stats.noise_scale;
  const double model = cal.stats.model_sigma_g;
  return kappa * kappa * dir.cwiseProduct(sig).squaredNorm() + model * model + std::max(0.0, param);
}

struct Result {
  double plumb_rms = 0, ellipsoid_rms = 0;
  double diff_mean = 0, diff_se = 0;  // paired: plumb² − ellipsoid² per held-out pose
  double z_rms = 0;  // held-out |a| − 1 over plumb's own predicted 1σ for it, RMS
  int folds_failed = 0;
  std::string model;
};

Result kfold(const std::vector<Reading>& poses) {
  Result res;
  double sp = 0, se = 0;
  int n = 0;
  std::vector<double> diffs;
  double z2 = 0;
  int nz = 0;
  for (int fold = 0; fold < 5; ++fold) {
    FitInput in;
    std::vector<Reading> test;
    std::vector<Eigen::RowVector3d> raws;
    for (size_t i = 0; i < poses.size(); ++i) {
      if (static_cast<int>(i % 5) == fold) {
        test.push_back(poses[i]);
      } else {
        in.sphere.push_back(poses[i]);
        raws.push_back(poses[i].raw);
      }
    }
    FitOptions fo;
    if (std::getenv("PLUMB_BENCH_NO_MOVING")) fo.moving_sigma = 0;
    auto fit = plumb::sensor::fit_calibration(in, fo);
    auto ell = plumb::sensor::fit_ellipsoid(raws);
    if (!fit.ok() || !ell.ok()) {
      ++res.folds_failed;
      if (!fit.ok()) res.model = fit.status().message();
      continue;
    }
    const auto& cal = fit->calibration;
    res.model = "N_inter " + std::to_string(cal.n_inter()) + ", x" +
                std::to_string(cal.stats.declared_ratio).substr(0, 5) + " declared";
    double fp = 0, fe = 0;
    for (const Reading& r : test) {
      const double ep0 = cal.apply(r.raw, cal.t0_c()).norm() - 1;
      const double ee0 = ((r.raw - ell->center) * ell->shape).norm() - 1;
      fp += ep0 * ep0, fe += ee0 * ee0;
    }
    if (std::getenv("PLUMB_BENCH_VERBOSE"))
      std::printf("  fold %d: plumb %.4e ellipsoid %.4e; used %d outliers %d moving %d; %s\n", fold,
                  std::sqrt(fp / test.size()), std::sqrt(fe / test.size()), cal.stats.points_used,
                  cal.stats.points_rejected_outlier, cal.stats.points_rejected_moving,
                  cal.stats.diagnosis.substr(0, 60).c_str());
    for (const Reading& r : test) {
      const double ep = cal.apply(r.raw, cal.t0_c()).norm() - 1;
      const double ee = ((r.raw - ell->center) * ell->shape).norm() - 1;
      sp += ep * ep;
      se += ee * ee;
      diffs.push_back(ep * ep - ee * ee);
      // Without declared spreads no per-reading noise is predicted (plumb apply gives none).
      if (r.sigma.minCoeff() > 0) z2 += ep * ep / radial_variance(cal, r), ++nz;
      ++n;
    }
  }
  for (double d : diffs) res.diff_mean += d / diffs.size();
  for (double d : diffs) res.diff_se += std::pow(d - res.diff_mean, 2);
  res.diff_se = diffs.size() > 1 ? std::sqrt(res.diff_se / (diffs.size() - 1) / diffs.size()) : 0;
  res.plumb_rms = n ? std::sqrt(sp / n) : NAN;
  res.z_rms = nz ? std::sqrt(z2 / nz) : NAN;
  res.ellipsoid_rms = n ? std::sqrt(se / n) : NAN;
  return res;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<Recording> recs;
  recs.push_back(read_recording(fs::path(PLUMB_SOURCE_DIR) / ".." / "shared" / "data" /
                                "xsens-static" / "xsens_acc.csv"));
  for (int a = 1; a < argc; ++a) {
    std::vector<fs::path> files;
    for (const auto& e : fs::recursive_directory_iterator(argv[a]))
      if (e.is_regular_file() && e.path().extension() == ".csv" &&
          e.path().parent_path().filename() != "extra")
        files.push_back(e.path());
    std::sort(files.begin(), files.end());
    std::vector<std::pair<fs::path, Recording>> small;
    for (const fs::path& f : files) {
      Recording r = read_recording(f);
      if (r.poses.size() < 15 && !r.poses.empty()) small.push_back({f.parent_path(), r});
      recs.push_back(std::move(r));
    }
    for (size_t i = 0; i < small.size(); ++i) {  // pool the small ones of one folder
      Recording pooled{small[i].first.filename().string() + "/(pooled)", {}, "pooled"};
      size_t j = i;
      for (; j < small.size() && small[j].first == small[i].first; ++j)
        pooled.poses.insert(pooled.poses.end(), small[j].second.poses.begin(),
                            small[j].second.poses.end());
      if (j - i > 1) recs.push_back(pooled);
      i = j - 1;
    }
  }
  std::printf("%-40s %6s %12s %12s %8s %6s %6s  %s\n", "recording", "poses", "plumb", "ellipsoid",
              "ratio", "z", "err/1σ", "model (last fold) / note");
  int worse = 0, compared = 0;
  for (const Recording& r : recs) {
    if (r.poses.size() < 15) {
      std::printf("%-40s %6zu  skipped: %s\n", r.name.c_str(), r.poses.size(),
                  r.poses.empty() ? r.note.c_str() : "fewer than 15 poses");
      continue;
    }
    const Result k = kfold(r.poses);
    const double ratio = k.plumb_rms / k.ellipsoid_rms;
    ++compared;
    // Worse only where the paired difference is larger than its own scatter allows (2 SE).
    const bool bad = !(ratio <= 1.0) && k.diff_mean > 2 * k.diff_se;
    worse += bad;
    std::printf("%-40s %6zu %12.4e %12.4e %8.3f %+6.1f %6.2f  %s; %s%s\n", r.name.c_str(),
                r.poses.size(), k.plumb_rms, k.ellipsoid_rms, ratio,
                k.diff_se > 0 ? k.diff_mean / k.diff_se : 0.0, k.z_rms, k.model.c_str(),
                r.note.c_str(), bad ? "  WORSE" : "");
  }
  std::printf(
      "%d recordings compared (held-out RMS of |a| - 1, 5 interleaved folds; z: the paired "
      "difference of squares over its standard error; err/1σ: RMS of plumb's held-out |a| - 1 "
      "over its own predicted 1σ, 1 when the prediction is true); plumb significantly worse than "
      "the ellipsoid (z > 2) on %d\n",
      compared, worse);
  return worse > 0 ? 1 : 0;
}
