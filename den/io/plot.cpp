#include <den/io/plot.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

namespace den {
namespace {
/// A string as a gnuplot single-quoted literal (a quote inside is doubled).
std::string quoted(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}
}  // namespace

std::string plot_png(const std::string& png, const std::vector<PlotSeries>& series, const PlotOptions& options) {
  if (series.empty()) return "no series to plot";
  if (std::system("command -v gnuplot > /dev/null 2>&1") != 0)
    return "gnuplot is not installed (apt-get install gnuplot-nox); the CSV holds the data";
  const std::string script = png + ".gp";
  {
    std::ofstream gp(script);
    if (!gp.good()) return "cannot write " + script;
    gp << "set terminal png size 800,500 noenhanced\n"
       << "set output " << quoted(png) << "\n"
       << "set datafile separator ','\n"
       << "set title " << quoted(options.title) << "\n"
       << "set xlabel " << quoted(options.x_label) << "\n"
       << "set ylabel " << quoted(options.y_label) << "\n"
       << "set grid\nset key outside right\n";
    if (options.log_x) gp << "set logscale x 2\n";
    if (options.log_y) gp << "set logscale y\n";
    gp << "plot ";
    for (size_t k = 0; k < series.size(); ++k) {
      const auto& s = series[k];
      const std::string y = "$" + std::to_string(s.y_column);
      const std::string using_y =
          s.filter_column > 0 ? "(strcol(" + std::to_string(s.filter_column) + ") eq " + quoted(s.filter_value) +
                                    " ? " + y + " : NaN)"
                              : std::to_string(s.y_column);
      gp << (k ? ", \\\n     " : "") << quoted(s.csv) << " every ::1 using " << s.x_column << ":" << using_y
         << " with " << (options.points ? "linespoints" : "lines") << " title " << quoted(s.title);
    }
    gp << "\n";
  }
  const std::string cmd = "gnuplot " + quoted(script) + " 2> " + quoted(png + ".log");
  const int rc = std::system(cmd.c_str());
  if (rc != 0) return "gnuplot failed (see " + png + ".log)";
  std::error_code ec;
  std::filesystem::remove(script, ec);
  std::filesystem::remove(png + ".log", ec);
  return "";
}

}  // namespace den
