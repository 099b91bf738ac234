// End-to-end tests of `osteomap report` and `map --report`, the report tested in a real browser: headless
// Chromium loads the page of a small `osteomap map` run with the page's self-test (#test), which renders,
// reads back the WebGL pixels, switches the colouring property and writes what it saw into <pre
// id="selftest">; the screenshot of the same load is decoded here (PNG via zlib) and the bone's pixels
// counted in the canvas. Skipped (ctest: skipped) when chromium is not installed.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli_support.h"
#include "osteomap/core/volume.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/report_html.h"

using namespace osteomap;
using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

//! A 1 mm CT-like volume with a ball of bone (label 1, radius 12 mm) whose grey level varies along x, so
//! that the mapped properties have a range; the ball's surface is a few thousand vertices.
void write_ball(const fs::path& dir) {
  Mat4 a = Mat4::Identity();
  a(0, 3) = -20.0, a(1, 3) = 5.0, a(2, 3) = 30.0;
  const Grid g({40, 40, 40}, a);
  ImageVolume img(g, -50.f);
  LabelVolume lab(g, 0);
  for (std::int64_t k = 0; k < 40; ++k)
    for (std::int64_t j = 0; j < 40; ++j)
      for (std::int64_t i = 0; i < 40; ++i) {
        const double r =
            std::sqrt((i - 19.5) * (i - 19.5) + (j - 19.5) * (j - 19.5) + (k - 19.5) * (k - 19.5));
        if (r < 12.0) {
          lab.at(i, j, k) = 1;
          img.at(i, j, k) = float(400.0 + 40.0 * (i - 19.5));
        } else {
          img.at(i, j, k) = float(-50.0 + 5.0 * (j - 19.5));
        }
      }
  io::write_image((dir / "ct.nii.gz").string(), img);
  io::write_labels((dir / "seg.nii.gz").string(), lab);
}

bool have_chromium() {
  return std::system("command -v chromium >/dev/null 2>&1") == 0;
}

struct Png {
  std::uint32_t width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  //!< 3 bytes per pixel, rows top to bottom
};

std::uint32_t be32(const std::string& s, std::size_t at) {
  return std::uint32_t(std::uint8_t(s[at])) << 24 | std::uint32_t(std::uint8_t(s[at + 1])) << 16 |
         std::uint32_t(std::uint8_t(s[at + 2])) << 8 | std::uint8_t(s[at + 3]);
}

//! A PNG of 8-bit RGB or RGBA, not interlaced (what Chromium writes): IDAT inflated, rows unfiltered.
Png decode_png(const std::string& file) {
  REQUIRE(file.size() > 8);
  REQUIRE(file.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0);
  Png png;
  int channels = 0;
  std::string idat;
  for (std::size_t at = 8; at + 8 <= file.size();) {
    const std::uint32_t len = be32(file, at);
    const std::string type = file.substr(at + 4, 4);
    REQUIRE(at + 12 + len <= file.size());
    if (type == "IHDR") {
      png.width = be32(file, at + 8);
      png.height = be32(file, at + 12);
      const int depth = std::uint8_t(file[at + 16]), colour = std::uint8_t(file[at + 17]);
      REQUIRE(depth == 8);
      REQUIRE((colour == 2 || colour == 6));
      REQUIRE(file[at + 20] == 0);  // not interlaced
      channels = colour == 2 ? 3 : 4;
    } else if (type == "IDAT") {
      idat += file.substr(at + 8, len);
    }
    at += 12 + len;
  }
  REQUIRE(channels > 0);
  const std::string raw = io::inflate_bytes(idat);
  const std::size_t stride = std::size_t(png.width) * channels;
  REQUIRE(raw.size() == (stride + 1) * png.height);
  std::vector<std::uint8_t> cur(stride), prev(stride, 0);
  png.rgb.reserve(std::size_t(png.width) * png.height * 3);
  for (std::uint32_t y = 0; y < png.height; ++y) {
    const int filter = std::uint8_t(raw[y * (stride + 1)]);
    for (std::size_t x = 0; x < stride; ++x) {
      const int v = std::uint8_t(raw[y * (stride + 1) + 1 + x]);
      const int left = x >= std::size_t(channels) ? cur[x - channels] : 0, up = prev[x],
                ul = x >= std::size_t(channels) ? prev[x - channels] : 0;
      int pred = 0;
      switch (filter) {
        case 0:
          pred = 0;
          break;
        case 1:
          pred = left;
          break;
        case 2:
          pred = up;
          break;
        case 3:
          pred = (left + up) / 2;
          break;
        case 4: {
          const int p = left + up - ul, pa = std::abs(p - left), pb = std::abs(p - up), pc = std::abs(p - ul);
          pred = pa <= pb && pa <= pc ? left : pb <= pc ? up : ul;
          break;
        }
        default:
          FAIL("PNG filter " << filter);
      }
      cur[x] = std::uint8_t((v + pred) & 255);
    }
    for (std::uint32_t x = 0; x < png.width; ++x)
      for (int c = 0; c < 3; ++c) png.rgb.push_back(cur[x * channels + c]);
    std::swap(cur, prev);
  }
  return png;
}

}  // namespace

TEST_CASE("cli report: map --report writes a report, report DIR rewrites it, bad folders exit 2",
          "[cli][report]") {
  TempDir d("cli_report");
  write_ball(d.path());
  const std::string out = d.str("texture");
  const Run r = run(d, "--quiet map --image " + q(d.str("ct.nii.gz")) + " --labels " +
                           q(d.str("seg.nii.gz")) + " --out " + q(out) + " --report");
  INFO(r.err);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.out, Contains("report.html"));
  REQUIRE(fs::is_regular_file(fs::path(out) / "report.html"));
  const std::string first = read_text(fs::path(out) / "report.html");
  fs::remove(fs::path(out) / "report.html");
  const Run again = run(d, "--quiet report " + q(out));
  INFO(again.err);
  REQUIRE(again.rc == 0);
  CHECK(read_text(fs::path(out) / "report.html") == first);  // same folder, same bytes

  // Not an osteomap output: one line on stderr, exit 2, nothing written.
  fs::create_directories(d.path() / "other");
  write_text(d.path() / "other" / "a.csv", "x\n1\n");
  const Run bad = run(d, "--quiet report " + q(d.str("other")));
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.err, Contains("not an osteomap output folder"));
  CHECK(std::count(bad.err.begin(), bad.err.end(), '\n') == 1);
  CHECK_FALSE(fs::exists(d.path() / "other" / "report.html"));
  CHECK(run(d, "--quiet report " + q(d.str("absent"))).rc == 2);
  // three.js missing: exit 2, names the variable, nothing written.
  fs::remove(fs::path(out) / "report.html");
  const std::string env = "OSTEOMAP_THREE_JS=" + q(d.str("none.js")) + " ";
  const std::string cmd =
      env + "\"" + OSTEOMAP_EXE + "\" --quiet report " + q(out) + " 2>" + q(d.str("e.txt"));
  const int status = std::system(cmd.c_str());
  CHECK(WEXITSTATUS(status) == 2);
  CHECK_THAT(read_text(d.path() / "e.txt"), Contains("OSTEOMAP_THREE_JS"));
  CHECK_FALSE(fs::exists(fs::path(out) / "report.html"));
}

TEST_CASE("cli report: headless Chromium renders the bone and switches its colours",
          "[cli][report][browser]") {
  if (!have_chromium()) {
    WARN("skipped: chromium not found (apt-get install chromium): the report was not tested in a browser");
    return;
  }
  TempDir d("cli_report_browser");
  write_ball(d.path());
  const std::string out = d.str("texture");
  const Run r = run(d, "--quiet map --image " + q(d.str("ct.nii.gz")) + " --labels " +
                           q(d.str("seg.nii.gz")) + " --out " + q(out) + " --report");
  INFO(r.err);
  REQUIRE(r.rc == 0);
  // One load: the self-test's DOM and a screenshot of the page after it (window 1280x900, device pixel ratio
  // 1).
  const std::string png = d.str("shot.png"), dom = d.str("dom.html"), log = d.str("chromium.log");
  const std::string cmd =
      "timeout 60 chromium --headless=new --no-sandbox --disable-gpu --use-angle=swiftshader "
      "--enable-unsafe-swiftshader --enable-logging=stderr --no-first-run --user-data-dir=" +
      q(d.str("profile")) + " --virtual-time-budget=5000 --window-size=1280,900 --screenshot=" + q(png) +
      " --dump-dom " + q("file://" + (fs::path(out) / "report.html").string() + "#test") + " >" + q(dom) +
      " 2>" + q(log);
  const int status = std::system(cmd.c_str());
  INFO(read_text(log));
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  const std::string html = read_text(dom);
  const auto a = html.find("<pre id=\"selftest\"");
  REQUIRE(a != std::string::npos);
  const auto b = html.find('>', a), e = html.find("</pre>", a);
  REQUIRE((b != std::string::npos && e != std::string::npos));
  // The JSON is HTML text: only &amp; &lt; &gt; &quot; can appear escaped.
  std::string text = html.substr(b + 1, e - b - 1);
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"&lt;", "<"}, {"&gt;", ">"}, {"&quot;", "\""}, {"&amp;", "&"}})
    for (std::size_t at; (at = text.find(from)) != std::string::npos;) text.replace(at, from.size(), to);
  INFO(text);
  const nlohmann::json t = nlohmann::json::parse(text);
  // No error in the page (window errors, rejected promises, console.error / console.warn).
  CHECK(t.at("errors").empty());
  // Chromium's own log: no console message of the page at error level, no uncaught exception.
  const std::string chromium_log = read_text(log);
  CHECK(chromium_log.find("Uncaught") == std::string::npos);
  CHECK(chromium_log.find(":ERROR:CONSOLE") == std::string::npos);
  CHECK(t.at("meshes") == 1);
  // Hover: the ray through the canvas centre hits the ball; the page names the mesh, a vertex and its value.
  const std::string hover = t.at("hover_centre");
  CHECK_THAT(hover, Contains("label_1 · vertex "));
  CHECK_THAT(hover, Contains(t.at("property_before").get<std::string>() + " = "));
  const int w = t.at("canvas")[0], h = t.at("canvas")[1];
  REQUIRE(w * h > 0);
  // The ball fills about a third of the view's height: well over 2 % of the canvas is drawn.
  CHECK(t.at("nonbackground_pixels").get<int>() > w * h / 50);
  // Switching the property recolours every vertex (hu_internal along x -> another property) and the image.
  REQUIRE_FALSE(t.at("property_after").is_null());
  CHECK(t.at("property_before") != t.at("property_after"));
  CHECK(t.at("changed_vertex_colours").get<int>() > t.at("vertex_colours").get<int>() / 2);
  CHECK(t.at("changed_pixels").get<int>() > t.at("nonbackground_pixels").get<int>() / 2);

  // The screenshot: the canvas region (minus its legend) has the rendered bone, coloured (not grey).
  const Png shot = decode_png(read_text(png));
  REQUIRE(shot.width == 1280);
  const auto& cr = t.at("canvas_rect");
  const auto& lr = t.at("legend_rect");
  const int x0 = cr[0], y0 = cr[1], cw = cr[2], ch = cr[3];
  const int lx = lr[0], ly = lr[1], lw = lr[2], lh = lr[3];
  REQUIRE(x0 + cw <= int(shot.width));
  REQUIRE(y0 + ch <= int(shot.height));
  int coloured = 0, area = 0;
  for (int y = y0; y < y0 + ch; ++y)
    for (int x = x0; x < x0 + cw; ++x) {
      if (x >= lx && x < lx + lw && y >= ly && y < ly + lh) continue;
      ++area;
      const std::uint8_t* p = &shot.rgb[(std::size_t(y) * shot.width + x) * 3];
      const int mx = std::max({p[0], p[1], p[2]}), mn = std::min({p[0], p[1], p[2]});
      if (mx - mn > 30) ++coloured;  // a colour map's colour, not the white background or grey UI
    }
  INFO("coloured " << coloured << " of " << area);
  CHECK(coloured > area / 50);
  // ... and not all of it: the white background around the bone is there.
  CHECK(coloured < area * 9 / 10);
}
