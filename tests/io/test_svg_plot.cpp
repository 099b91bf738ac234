// SVG plots: nice ticks, data → pixel mapping, escaping, determinism, errors.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <regex>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/io/svg_plot.h"
#include "support.h"

namespace io = osteomap::io;

namespace {

std::vector<double> numbers_after(const std::string& svg, const std::string& attr) {
  std::vector<double> out;
  const std::regex re(attr + "=\"(-?[0-9.]+)\"");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), re); it != std::sregex_iterator(); ++it)
    out.push_back(std::stod((*it)[1].str()));
  return out;
}

}  // namespace

TEST_CASE("svg plot: nice ticks", "[svg]") {
  const auto u = io::nice_ticks(0.0, 1.0, 5);
  REQUIRE(u.size() == 6);
  for (std::size_t i = 0; i < u.size(); ++i) CHECK(u[i] == Approx(0.2 * double(i)).margin(1e-15));
  const auto t = io::nice_ticks(3.7, 62.0, 6);  // raw step 9.7 → 10
  REQUIRE(t.size() == 6);
  for (std::size_t i = 0; i < t.size(); ++i) CHECK(t[i] == Approx(10.0 * double(i + 1)));
  const auto h = io::nice_ticks(-1030.0, 960.0, 6);  // raw 331.7 → 500
  CHECK(h == std::vector<double>{-1000.0, -500.0, 0.0, 500.0});
  const auto s = io::nice_ticks(0.0012, 0.0031, 4);  // raw 0.000475 → 0.0005
  REQUIRE(s.size() == 4);
  CHECK(s.front() == Approx(0.0015));
  CHECK(s.back() == Approx(0.003));
  CHECK_THROWS_AS(io::nice_ticks(1.0, 1.0), osteomap::InvalidInput);
  CHECK_THROWS_AS(io::nice_ticks(0.0, NAN), osteomap::InvalidInput);
}

TEST_CASE("svg plot: markers land at their data coordinates, labels are escaped, same plot, same bytes",
          "[svg]") {
  io::SvgPlot p;
  p.title = "T <vs> HU & more";
  p.x_label = "T (mm)";
  p.y_label = "HU";
  p.x_min = 0, p.x_max = 100, p.y_min = -50, p.y_max = 50;
  io::SvgSeries m;
  m.name = "body";
  m.style = io::SvgSeries::Style::Markers;
  m.x = {0, 100, 50, NAN};
  m.y = {-50, 50, 0, 1};
  m.labels = {"a", "b", "c", "d"};
  m.highlight = {false, true, false, false};
  m.width = 4;
  p.series.push_back(m);
  const std::string svg = io::render_svg(p);
  CHECK(svg.find("T &lt;vs&gt; HU &amp; more") != std::string::npos);
  CHECK(svg.find("<vs>") == std::string::npos);
  // Plot area: left 78, top 40, width 720 − 78 − 170 = 472, height 440 − 40 − 62 = 338.
  const auto cx = numbers_after(svg, "cx"), cy = numbers_after(svg, "cy");
  // 3 finite markers + 1 highlight ring + 1 legend marker.
  REQUIRE(cx.size() == 5);
  CHECK(cx[0] == Approx(78.0));
  CHECK(cy[0] == Approx(40.0 + 338.0));
  CHECK(cx[1] == Approx(78.0 + 472.0));
  CHECK(cy[1] == Approx(40.0));
  CHECK(cx[2] == Approx(78.0 + 472.0));  // the ring around the highlighted marker
  CHECK(cx[3] == Approx(78.0 + 236.0));
  CHECK(cy[3] == Approx(40.0 + 169.0));
  CHECK(svg.find(">d<") == std::string::npos);  // the NaN point is skipped with its label
  CHECK(io::render_svg(p) == svg);
  CHECK(svg.rfind("<?xml", 0) == 0);
  CHECK(svg.substr(svg.size() - 7) == "</svg>\n");
}

TEST_CASE("svg plot: a line breaks at NaN, nothing to plot is an error, written atomically", "[svg]") {
  io::SvgPlot p;
  io::SvgSeries l;
  l.x = {0, 1, 2, 3, 4};
  l.y = {0, 1, NAN, 3, 4};
  p.series.push_back(l);
  io::SvgVLine v;
  v.x = 2.5;
  v.text = "T1 2.5 mm";
  p.vlines.push_back(v);
  const std::string svg = io::render_svg(p);
  const std::regex path_re("<path class=\"series\" d=\"([^\"]*)\"");
  std::smatch m;
  REQUIRE(std::regex_search(svg, m, path_re));
  const std::string d = m[1].str();
  CHECK(std::count(d.begin(), d.end(), 'M') == 2);  // two pieces
  CHECK(std::count(d.begin(), d.end(), 'L') == 2);
  CHECK(svg.find("T1 2.5 mm") != std::string::npos);

  io::SvgPlot empty;
  io::SvgSeries e;
  e.x = {NAN};
  e.y = {1};
  empty.series.push_back(e);
  CHECK_THROWS_AS(io::render_svg(empty), osteomap::InvalidInput);

  osteomap::test::TempDir dir("svg");
  io::write_svg(dir.str("a.svg"), p);
  CHECK(std::filesystem::file_size(dir.str("a.svg")) == svg.size());
  CHECK_THROWS_AS(io::write_svg(dir.str("missing/a.svg"), p), osteomap::IoError);
}
