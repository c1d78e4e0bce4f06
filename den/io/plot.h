#pragma once
// Line plots as PNG for the benchmarks' curves, drawn by gnuplot (Debian's gnuplot-nox) from a CSV the caller
// wrote. The CSV is the result; the plot is a view of it, so a missing gnuplot is reported, not fatal.
#include <string>
#include <vector>

namespace den {

struct PlotSeries {
  std::string title;
  std::string csv;     ///< comma-separated file with a header row
  int x_column = 1;    ///< 1-based columns
  int y_column = 2;
  /// Plot only rows whose column `filter_column` (1-based, 0: none) equals `filter_value` (long-format CSVs).
  int filter_column = 0;
  std::string filter_value;
};

struct PlotOptions {
  std::string title, x_label, y_label;
  bool log_x = false;
  bool log_y = false;
  bool points = true;  ///< linespoints (true) or lines
};

/// Draw the series into `png` (800 x 500). Returns "" on success, else why no plot was made (gnuplot missing
/// or failing); the caller says so and carries on.
std::string plot_png(const std::string& png, const std::vector<PlotSeries>& series, const PlotOptions& options);

}  // namespace den
