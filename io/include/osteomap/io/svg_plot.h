#pragma once
//! \file svg_plot.h
//! \brief Small, dependency-free 2-D plots written as standalone SVG files (axes, ticks, units, legend):
//! line curves, scatter markers with text labels, vertical marker lines. Readable in any browser.
//!
//! Coordinates are data units; the axes span the data (plus 4 % padding) unless given. Ticks are "nice"
//! numbers (1, 2, 2.5 or 5 × 10^k). Numbers are printed with fixed precision, so the same plot gives the same
//! bytes.
#include <string>
#include <vector>

namespace osteomap::io {

struct SvgSeries {
  enum class Style { Line, Markers };
  std::string name;                 //!< legend entry ("" = not in the legend)
  std::vector<double> x, y;         //!< points (non-finite ones are skipped; a Line breaks there)
  std::vector<std::string> labels;  //!< optional text beside each marker (Markers only)
  std::string color = "#1f77b4";
  Style style = Style::Line;
  double width = 1.5;           //!< line width or marker radius (px)
  std::string dash;             //!< SVG stroke-dasharray, e.g. "4,3" ("" = solid)
  std::vector<bool> highlight;  //!< Markers: ring drawn around the marker where true (e.g. outliers)
};

struct SvgVLine {
  double x = 0;
  std::string text;  //!< written at the top of the line
  std::string color = "#555555";
  std::string dash;
  double width = 1.0;
};

struct SvgPlot {
  std::string title;
  std::string x_label;  //!< with its unit, e.g. "distance from the body centroid (mm)"
  std::string y_label;
  std::vector<SvgSeries> series;
  std::vector<SvgVLine> vlines;
  std::string note;                  //!< one line under the plot (e.g. a legend for the highlight ring)
  double width = 720, height = 440;  //!< px (the picture widens when long legend entries need room)
  // Axis ranges; NaN (default) = from the data.
  double x_min, x_max, y_min, y_max;
  SvgPlot();
};

//! "Nice" tick positions covering [lo, hi] with about `target` intervals (lo < hi).
std::vector<double> nice_ticks(double lo, double hi, int target = 6);

//! The plot as SVG text. \throw InvalidInput when there is nothing finite to plot.
std::string render_svg(const SvgPlot& plot);

//! Writes render_svg(plot) atomically. \throw IoError, InvalidInput.
void write_svg(const std::string& path, const SvgPlot& plot);

}  // namespace osteomap::io
