// Plots of the paper's figures, drawn by gnuplot (pngcairo) from data the caller computes.
//
// Each function writes `<dir>/<name>.dat` (whitespace-separated columns, blank lines between
// curves) and `<dir>/<name>.gp` (the gnuplot script, kept so that a user can restyle and rerun
// it), runs `gnuplot <name>.gp` in `dir`, and returns the PNG's path, or kUnavailable when
// gnuplot is missing or fails (the data and script are still there).
//
//   plot::Curve c{"naive", xs, ys};
//   auto png = plot::lines(dir, "fig7", "Interpolation function", "x (g)", "C (g)", {c});
#pragma once

#include <string>
#include <vector>

#include "core/status.h"

namespace plumb::plot {

struct Curve {
  std::string title;
  std::vector<double> x, y;
  std::string style = "lines";  // gnuplot style: "lines", "points pt 7 ps 0.4", ...
};

// One panel of 2-D curves. Curves with an empty x vector are skipped.
Result<std::string> lines(const std::string& dir, const std::string& name, const std::string& title,
                          const std::string& xlabel, const std::string& ylabel,
                          const std::vector<Curve>& curves, bool equal_axes = false);

// Several panels side by side (multiplot), or one above the other with `stacked` (a taller
// image: 1100 × 600 per panel), each a list of curves; all share the labels.
Result<std::string> panels(const std::string& dir, const std::string& name,
                           const std::vector<std::string>& titles, const std::string& xlabel,
                           const std::string& ylabel, const std::vector<std::vector<Curve>>& curves,
                           bool equal_axes, bool stacked = false);

// Points on (or near) the unit sphere in 3-D, coloured by `value` (e.g. the residual).
Result<std::string> sphere_points(const std::string& dir, const std::string& name,
                                  const std::string& title, const std::vector<double>& x,
                                  const std::vector<double>& y, const std::vector<double>& z,
                                  const std::vector<double>& value, const std::string& cblabel);

// Aitoff projection of (longitude, latitude) in radians, longitude in (−π, π]: x, y of the
// map (Snyder's Aitoff: x = 2 cos φ sin(λ/2) / sinc α, y = sin φ / sinc α, α =
// acos(cos φ cos(λ/2))). Output in radians-like map units, x ∈ [−π, π], y ∈ [−π/2, π/2].
void aitoff(double lon_rad, double lat_rad, double* x, double* y);

}  // namespace plumb::plot
