#include "plot/plot.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "io/csv.h"

namespace plumb::plot {
namespace {

std::string quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) out += (c == '"' ? '\'' : c);
  return out + "\"";
}

// Writes the curves as gnuplot data blocks (index k = curve k) and returns the plot clause.
std::string write_blocks(std::ostream& dat, const std::string& file,
                         const std::vector<Curve>& curves, int* index) {
  std::string clause;
  for (const Curve& c : curves) {
    if (c.x.empty()) continue;
    for (size_t i = 0; i < c.x.size(); ++i) {
      if (std::isnan(c.x[i]) || std::isnan(c.y[i])) {
        dat << "\n";  // a break in the curve
      } else {
        dat << io::format_number(c.x[i]) << " " << io::format_number(c.y[i]) << "\n";
      }
    }
    dat << "\n\n";
    if (!clause.empty()) clause += ", ";
    clause += quote(file) + " index " + std::to_string(*index) + " with " + c.style + " title " +
              quote(c.title);
    ++*index;
  }
  return clause;
}

Result<std::string> run(const std::string& dir, const std::string& name,
                        const std::string& script) {
  if (Status s = io::try_write_file_atomic(dir + "/" + name + ".gp", script); !s.ok()) return s;
  const std::string cmd =
      "cd '" + dir + "' && gnuplot '" + name + ".gp' >/dev/null 2>'" + name + ".gp.log'";
  if (std::system(cmd.c_str()) != 0) {
    return Status(StatusCode::kUnavailable,
                  "gnuplot failed on " + dir + "/" + name + ".gp (see " + name + ".gp.log)");
  }
  return dir + "/" + name + ".png";
}

const char* kTerminal = "set terminal pngcairo size 1100,800 font 'Sans,11'\n";

}  // namespace

Result<std::string> lines(const std::string& dir, const std::string& name, const std::string& title,
                          const std::string& xlabel, const std::string& ylabel,
                          const std::vector<Curve>& curves, bool equal_axes) {
  return panels(dir, name, {title}, xlabel, ylabel, {curves}, equal_axes);
}

Result<std::string> panels(const std::string& dir, const std::string& name,
                           const std::vector<std::string>& titles, const std::string& xlabel,
                           const std::string& ylabel, const std::vector<std::vector<Curve>>& curves,
                           bool equal_axes, bool stacked) {
  std::ostringstream dat;
  std::ostringstream gp;
  if (stacked && curves.size() > 1) {
    gp << "set terminal pngcairo size 1100," << 600 * curves.size() << " font 'Sans,11'\n";
  } else {
    gp << kTerminal;
  }
  gp << "set output '" << name << ".png'\n";
  gp << "set xlabel " << quote(xlabel) << "\nset ylabel " << quote(ylabel) << "\n";
  gp << "set grid\nset key outside bottom center horizontal\n";
  if (equal_axes) gp << "set size ratio -1\n";
  if (curves.size() > 1) {
    gp << "set multiplot layout " << (stacked ? curves.size() : 1) << ","
       << (stacked ? 1 : curves.size()) << "\n";
  }
  int index = 0;
  for (size_t p = 0; p < curves.size(); ++p) {
    gp << "set title " << quote(p < titles.size() ? titles[p] : "") << "\n";
    const std::string clause = write_blocks(dat, name + ".dat", curves[p], &index);
    gp << "plot " << (clause.empty() ? "0 notitle" : clause) << "\n";
  }
  if (curves.size() > 1) gp << "unset multiplot\n";
  if (Status s = io::try_write_file_atomic(dir + "/" + name + ".dat", dat.str()); !s.ok()) return s;
  return run(dir, name, gp.str());
}

Result<std::string> sphere_points(const std::string& dir, const std::string& name,
                                  const std::string& title, const std::vector<double>& x,
                                  const std::vector<double>& y, const std::vector<double>& z,
                                  const std::vector<double>& value, const std::string& cblabel) {
  std::ostringstream dat;
  for (size_t i = 0; i < x.size(); ++i) {
    dat << io::format_number(x[i]) << " " << io::format_number(y[i]) << " "
        << io::format_number(z[i]) << " " << io::format_number(value[i]) << "\n";
  }
  if (Status s = io::try_write_file_atomic(dir + "/" + name + ".dat", dat.str()); !s.ok()) return s;
  std::ostringstream gp;
  gp << kTerminal << "set output '" << name << ".png'\n";
  gp << "set title " << quote(title) << "\nset view equal xyz\nset view 60,30\n";
  gp << "set xlabel 'x'\nset ylabel 'y'\nset zlabel 'z'\nset cblabel " << quote(cblabel) << "\n";
  gp << "set palette defined (-1 'blue', 0 'grey90', 1 'red')\n";
  gp << "splot '" << name << ".dat' using 1:2:3:4 with points pt 7 ps 0.6 palette notitle\n";
  return run(dir, name, gp.str());
}

void aitoff(double lon_rad, double lat_rad, double* x, double* y) {
  const double alpha = std::acos(std::cos(lat_rad) * std::cos(lon_rad / 2));
  const double sinc = alpha < 1e-12 ? 1.0 : std::sin(alpha) / alpha;
  *x = 2 * std::cos(lat_rad) * std::sin(lon_rad / 2) / sinc;
  *y = std::sin(lat_rad) / sinc;
}

}  // namespace plumb::plot
