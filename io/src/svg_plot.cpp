// Standalone SVG plots: axes with nice ticks, curves, markers with labels, vertical lines, legend.
#include "osteomap/io/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "osteomap/core/errors.h"
#include "osteomap/io/atomic_file.h"

namespace osteomap::io {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string num(double v, int decimals = 2) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", decimals, v);
  std::string s = b;
  if (s == "-0" || s == "-0.0" || s == "-0.00") s = s.substr(1);
  return s;
}

std::string escape(const std::string& t) {
  std::string o;
  for (char c : t) {
    switch (c) {
      case '&':
        o += "&amp;";
        break;
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '"':
        o += "&quot;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

//! Decimals needed to print ticks of this step exactly.
int tick_decimals(double step) {
  int d = 0;
  while (d < 8 && std::abs(step * std::pow(10.0, d) - std::round(step * std::pow(10.0, d))) > 1e-6) ++d;
  return d;
}

}  // namespace

SvgPlot::SvgPlot() : x_min(kNaN), x_max(kNaN), y_min(kNaN), y_max(kNaN) {}

std::vector<double> nice_ticks(double lo, double hi, int target) {
  if (!(std::isfinite(lo) && std::isfinite(hi) && lo < hi) || target < 1)
    throw InvalidInput("nice_ticks: need finite lo < hi and target >= 1");
  const double raw = (hi - lo) / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = 10.0 * mag;
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0})
    if (m * mag >= raw * (1 - 1e-9)) {
      step = m * mag;
      break;
    }
  std::vector<double> t;
  const double first = std::ceil(lo / step - 1e-9) * step;
  for (int i = 0; i < 10000; ++i) {
    const double v = first + i * step;
    if (v > hi + step * 1e-9) break;
    t.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
  }
  return t;
}

std::string render_svg(const SvgPlot& p) {
  // Data range.
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const auto& s : p.series)
    for (std::size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i)
      if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) {
        x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
        y0 = std::min(y0, s.y[i]), y1 = std::max(y1, s.y[i]);
      }
  for (const auto& v : p.vlines)
    if (std::isfinite(v.x)) x0 = std::min(x0, v.x), x1 = std::max(x1, v.x);
  if (!(x0 <= x1) || !(y0 <= y1)) throw InvalidInput("plot '" + p.title + "': nothing finite to plot");
  auto pad = [](double& a, double& b) {
    if (a == b) {
      const double d = a == 0 ? 1.0 : std::abs(a) * 0.1;
      a -= d, b += d;
    } else {
      const double d = 0.04 * (b - a);
      a -= d, b += d;
    }
  };
  pad(x0, x1);
  pad(y0, y1);
  if (std::isfinite(p.x_min)) x0 = p.x_min;
  if (std::isfinite(p.x_max)) x1 = p.x_max;
  if (std::isfinite(p.y_min)) y0 = p.y_min;
  if (std::isfinite(p.y_max)) y1 = p.y_max;
  if (!(x0 < x1) || !(y0 < y1)) throw InvalidInput("plot '" + p.title + "': empty axis range");

  // The legend sits right of the plot area; the picture widens for long legend entries.
  std::size_t legend_chars = 0;
  for (const auto& s : p.series) legend_chars = std::max(legend_chars, s.name.size());
  const double left = 78, top = 40, bottom = 62;
  const double pw = p.width - left - 170, ph = p.height - top - bottom;
  const double right = std::max(170.0, 48.0 + 6.6 * double(legend_chars));
  const double total_w = left + pw + right;
  auto X = [&](double x) { return left + (x - x0) / (x1 - x0) * pw; };
  auto Y = [&](double y) { return top + (y1 - y) / (y1 - y0) * ph; };
  auto inside = [&](double x, double y) { return x >= x0 && x <= x1 && y >= y0 && y <= y1; };

  std::ostringstream o;
  o << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << num(total_w, 0) << "\" height=\""
    << num(p.height, 0) << "\" viewBox=\"0 0 " << num(total_w, 0) << " " << num(p.height, 0)
    << "\" font-family=\"Helvetica, Arial, sans-serif\" font-size=\"12\">\n"
    << "<rect x=\"0\" y=\"0\" width=\"" << num(total_w, 0) << "\" height=\"" << num(p.height, 0)
    << "\" fill=\"white\"/>\n";
  o << "<text x=\"" << num(left + pw / 2)
    << "\" y=\"22\" text-anchor=\"middle\" font-size=\"14\" font-weight=\"bold\">" << escape(p.title)
    << "</text>\n";
  // Frame, grid and ticks.
  o << "<g class=\"axes\" stroke=\"#000\" fill=\"none\"><rect x=\"" << num(left) << "\" y=\"" << num(top)
    << "\" width=\"" << num(pw) << "\" height=\"" << num(ph) << "\"/></g>\n";
  const auto xt = nice_ticks(x0, x1, 8), yt = nice_ticks(y0, y1, 6);
  const int xd = xt.size() > 1 ? tick_decimals(xt[1] - xt[0]) : 2,
            yd = yt.size() > 1 ? tick_decimals(yt[1] - yt[0]) : 2;
  o << "<g class=\"xticks\">\n";
  for (double t : xt) {
    o << "<line x1=\"" << num(X(t)) << "\" y1=\"" << num(top) << "\" x2=\"" << num(X(t)) << "\" y2=\""
      << num(top + ph) << "\" stroke=\"#e5e5e5\"/><line x1=\"" << num(X(t)) << "\" y1=\"" << num(top + ph)
      << "\" x2=\"" << num(X(t)) << "\" y2=\"" << num(top + ph + 5) << "\" stroke=\"#000\"/><text x=\""
      << num(X(t)) << "\" y=\"" << num(top + ph + 18) << "\" text-anchor=\"middle\">" << num(t, xd)
      << "</text>\n";
  }
  o << "</g>\n<g class=\"yticks\">\n";
  for (double t : yt) {
    o << "<line x1=\"" << num(left) << "\" y1=\"" << num(Y(t)) << "\" x2=\"" << num(left + pw) << "\" y2=\""
      << num(Y(t)) << "\" stroke=\"#e5e5e5\"/><line x1=\"" << num(left - 5) << "\" y1=\"" << num(Y(t))
      << "\" x2=\"" << num(left) << "\" y2=\"" << num(Y(t)) << "\" stroke=\"#000\"/><text x=\""
      << num(left - 8) << "\" y=\"" << num(Y(t) + 4) << "\" text-anchor=\"end\">" << num(t, yd)
      << "</text>\n";
  }
  o << "</g>\n";
  o << "<text x=\"" << num(left + pw / 2) << "\" y=\"" << num(top + ph + 40) << "\" text-anchor=\"middle\">"
    << escape(p.x_label) << "</text>\n";
  o << "<text transform=\"translate(18," << num(top + ph / 2) << ") rotate(-90)\" text-anchor=\"middle\">"
    << escape(p.y_label) << "</text>\n";
  // Vertical lines.
  for (const auto& v : p.vlines) {
    if (!std::isfinite(v.x) || v.x < x0 || v.x > x1) continue;
    o << "<line class=\"vline\" x1=\"" << num(X(v.x)) << "\" y1=\"" << num(top) << "\" x2=\"" << num(X(v.x))
      << "\" y2=\"" << num(top + ph) << "\" stroke=\"" << v.color << "\" stroke-width=\"" << num(v.width)
      << "\"";
    if (!v.dash.empty()) o << " stroke-dasharray=\"" << v.dash << "\"";
    o << "/>\n";
    if (!v.text.empty())
      o << "<text x=\"" << num(X(v.x) + 3) << "\" y=\"" << num(top + 12) << "\" fill=\"" << v.color << "\">"
        << escape(v.text) << "</text>\n";
  }
  // Series.
  for (const auto& s : p.series) {
    const std::size_t n = std::min(s.x.size(), s.y.size());
    if (s.style == SvgSeries::Style::Line) {
      std::string d;
      bool pen = false;
      for (std::size_t i = 0; i < n; ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || !inside(s.x[i], s.y[i])) {
          pen = false;
          continue;
        }
        d += (pen ? " L" : " M") + num(X(s.x[i])) + " " + num(Y(s.y[i]));
        pen = true;
      }
      if (d.empty()) continue;
      o << "<path class=\"series\" d=\"" << d.substr(1) << "\" fill=\"none\" stroke=\"" << s.color
        << "\" stroke-width=\"" << num(s.width) << "\"";
      if (!s.dash.empty()) o << " stroke-dasharray=\"" << s.dash << "\"";
      o << "/>\n";
    } else {
      o << "<g class=\"markers\" fill=\"" << s.color << "\">\n";
      for (std::size_t i = 0; i < n; ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || !inside(s.x[i], s.y[i])) continue;
        o << "<circle cx=\"" << num(X(s.x[i])) << "\" cy=\"" << num(Y(s.y[i])) << "\" r=\"" << num(s.width)
          << "\"/>";
        if (i < s.highlight.size() && s.highlight[i])
          o << "<circle cx=\"" << num(X(s.x[i])) << "\" cy=\"" << num(Y(s.y[i])) << "\" r=\""
            << num(s.width + 4) << "\" fill=\"none\" stroke=\"#000\" stroke-width=\"1.5\"/>";
        if (i < s.labels.size() && !s.labels[i].empty())
          o << "<text x=\"" << num(X(s.x[i]) + s.width + 2) << "\" y=\"" << num(Y(s.y[i]) - s.width - 1)
            << "\" font-size=\"10\" fill=\"#333\">" << escape(s.labels[i]) << "</text>";
        o << "\n";
      }
      o << "</g>\n";
    }
  }
  // Legend, right of the plot.
  double ly = top + 8;
  o << "<g class=\"legend\">\n";
  for (const auto& s : p.series) {
    if (s.name.empty()) continue;
    const double lx = left + pw + 14;
    if (s.style == SvgSeries::Style::Line) {
      o << "<line x1=\"" << num(lx) << "\" y1=\"" << num(ly) << "\" x2=\"" << num(lx + 22) << "\" y2=\""
        << num(ly) << "\" stroke=\"" << s.color << "\" stroke-width=\"" << num(s.width) << "\"";
      if (!s.dash.empty()) o << " stroke-dasharray=\"" << s.dash << "\"";
      o << "/>";
    } else {
      o << "<circle cx=\"" << num(lx + 11) << "\" cy=\"" << num(ly) << "\" r=\""
        << num(std::max(3.0, s.width)) << "\" fill=\"" << s.color << "\"/>";
    }
    o << "<text x=\"" << num(lx + 28) << "\" y=\"" << num(ly + 4) << "\">" << escape(s.name) << "</text>\n";
    ly += 18;
  }
  o << "</g>\n";
  if (!p.note.empty())
    o << "<text x=\"" << num(left) << "\" y=\"" << num(p.height - 8) << "\" font-size=\"10\" fill=\"#444\">"
      << escape(p.note) << "</text>\n";
  o << "</svg>\n";
  return o.str();
}

void write_svg(const std::string& path, const SvgPlot& plot) {
  const std::string text = render_svg(plot);
  write_file_atomically(path, [&](std::ostream& os) { os << text; });
}

}  // namespace osteomap::io
