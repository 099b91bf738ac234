// Label checks (issue 10 part 4): an image given as a mask, labels of another convention, merged vertebrae,
// vertebrae out of cranio-caudal order, bones cut by the field of view. Oracle: hand-built volumes and the
// real masks of ../shared/data (skipped when absent).
#include <algorithm>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/spine.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using osteomap::Grid;
using osteomap::LabelConvention;
using osteomap::LabelVolume;
using osteomap::Vec3;

namespace {

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const osteomap::InvalidInput& e) {
    return e.what();
  }
  return "";
}

//! A column of boxes along z, label per box (top box first = most superior).
LabelVolume column(const std::vector<int>& top_to_bottom, std::int64_t box = 6) {
  const std::int64_t n = std::int64_t(top_to_bottom.size());
  LabelVolume v(Grid::axis_aligned({10, 10, n * box + 2}, Vec3(2, 2, 2)));
  for (std::int64_t b = 0; b < n; ++b)
    for (std::int64_t k = 1 + b * box; k < 1 + (b + 1) * box - 1; ++k)
      for (std::int64_t j = 2; j < 8; ++j)
        for (std::int64_t i = 2; i < 8; ++i)
          v.at(i, j, 1 + n * box - 1 - (k - 1)) = top_to_bottom[std::size_t(b)];  // box 0 at the top (high k)
  return v;
}

}  // namespace

TEST_CASE("label checks: an image is not a label mask", "[labels]") {
  LabelVolume ct(Grid::axis_aligned({20, 20, 20}, Vec3(1, 1, 1)));
  for (std::size_t t = 0; t < ct.data.size(); ++t) ct.data[t] = std::int32_t(t % 2000) - 1024;  // HU-like
  const std::string m = message_of([&] { osteomap::require_label_map(ct); });
  INFO(m);
  CHECK(m.find("is this an image rather than a label mask?") != std::string::npos);
  CHECK(m.find("negative (min -1024)") != std::string::npos);
  // Unsigned image data: no negatives, but 2000 distinct values.
  for (auto& v : ct.data) v += 1024;
  CHECK(message_of([&] { osteomap::require_label_map(ct); }).find("more than 500 distinct values") !=
        std::string::npos);
  // A real mask: 500 labels is still a mask (TotalSegmentator has 117).
  for (std::size_t t = 0; t < ct.data.size(); ++t) ct.data[t] = std::int32_t(t % 501);
  CHECK_NOTHROW(osteomap::require_label_map(ct));
  CHECK_NOTHROW(osteomap::require_label_map(osteomap::make_spine_phantom({}).labels));
}

TEST_CASE("label checks: bones at the volume's border", "[labels]") {
  LabelVolume v(Grid::axis_aligned({8, 9, 10}, Vec3(1, 1, 1)));
  v.at(0, 4, 4) = 3;  // i = 0
  v.at(4, 4, 9) = 3;  // k = max
  v.at(4, 4, 4) = 5;  // inside
  v.at(7, 8, 0) = 6;  // a corner: i = max, j = max, k = 0
  const auto b = osteomap::labels_at_border(v);
  REQUIRE(b.size() == 2);
  CHECK(b.at(3) == std::vector<std::string>{"i=0", "k=max"});
  CHECK(b.at(6) == std::vector<std::string>{"i=max", "j=max", "k=0"});
  CHECK(osteomap::join_border_axes(b.at(3)) == "i=0, k=max");
}

TEST_CASE("label checks: labels of another convention are refused with the one that fits", "[labels]") {
  // TotalSegmentator ids (L1–L5 = 31…27, organs) under the VerSe convention (27 is no VerSe id, 28 is T13).
  const std::vector<int> tseg{1, 5, 27, 28, 29, 30, 31, 92};
  const std::string m = message_of([&] { osteomap::require_spine_convention(tseg, LabelConvention::Verse); });
  INFO(m);
  CHECK(m.find("labels 27, 29, 30, 31, 92 are not labels of --convention verse") != std::string::npos);
  CHECK(m.find("fit --convention totalseg") != std::string::npos);
  CHECK_NOTHROW(osteomap::require_spine_convention(tseg, LabelConvention::TotalSeg));
  // VerSe ids L1–L5 under totalseg: organs there, no vertebra.
  const std::string v = message_of([&] {
    osteomap::require_spine_convention({20, 21, 22, 23, 24}, LabelConvention::TotalSeg);
  });
  CHECK(v.find("no vertebra label under --convention totalseg") != std::string::npos);
  CHECK(v.find("--convention verse") != std::string::npos);
  // total_mr: one label for every vertebra.
  const std::string mr = message_of([&] {
    osteomap::require_spine_convention({18, 19, 20}, LabelConvention::TotalMr);
  });
  CHECK(mr.find("holds every vertebra as one label") != std::string::npos);
  CHECK(osteomap::label_name(19, LabelConvention::TotalMr) == std::string("vertebrae"));
  CHECK_FALSE(osteomap::is_vertebra(19, LabelConvention::TotalMr));
}

TEST_CASE("label checks: vertebrae must descend cranio-caudally", "[labels]") {
  // VerSe L1 (20) above L2 (21) above L3 (22): fine; swapped: refused, naming both.
  CHECK_NOTHROW(osteomap::require_vertebra_order(column({20, 21, 22}), {20, 21, 22}, LabelConvention::Verse));
  const std::string m = message_of([&] {
    osteomap::require_vertebra_order(column({20, 22, 21}), {20, 21, 22}, LabelConvention::Verse);
  });
  INFO(m);
  CHECK(m.find("labels 21 (L2) and 22 (L3) are not in cranio-caudal order") != std::string::npos);
  // Side by side (left/right muscles read as C4/C5 under totalseg): the same height is refused too.
  LabelVolume side(Grid::axis_aligned({20, 10, 10}, Vec3(1, 1, 1)));
  for (std::int64_t k = 2; k < 8; ++k)
    for (std::int64_t j = 2; j < 8; ++j) {
      for (std::int64_t i = 1; i < 8; ++i) side.at(i, j, k) = 46;
      for (std::int64_t i = 12; i < 19; ++i) side.at(i, j, k) = 47;
    }
  CHECK_THROWS_AS(osteomap::require_vertebra_order(side, {46, 47}, LabelConvention::TotalSeg),
                  osteomap::InvalidInput);
}

TEST_CASE("label checks: a vertebra label taller than 100 mm holds several vertebrae", "[labels]") {
  // Every vertebra merged into one label (a total_mr-style mask read as VerSe: 19 is T12 there) ran as one
  // "T12" with thresholds and a trabecular density. Column boxes of 2 mm voxels: 50 voxels span 100 mm by
  // their box (the limit, kept), 51 span 102 mm (refused).
  const LabelVolume tall = column({19}, 51), taller = column({19}, 52);
  CHECK_NOTHROW(osteomap::require_one_vertebra_per_label(osteomap::label_boxes(tall), tall.grid, {19},
                                                         LabelConvention::Verse));
  const std::string m = message_of([&] {
    osteomap::require_one_vertebra_per_label(osteomap::label_boxes(taller), taller.grid, {19},
                                             LabelConvention::Verse);
  });
  INFO(m);
  CHECK(m.find("label 19 (T12) spans 102 mm from foot to head") != std::string::npos);
  CHECK(m.find("holds several vertebrae") != std::string::npos);
  // The spine checks refuse it, and name the convention whose label 19 is every vertebra.
  const std::string s = message_of([&] {
    osteomap::require_spine_mask(osteomap::label_boxes(taller), taller.grid, LabelConvention::Verse);
  });
  INFO(s);
  CHECK(s.find("holds several vertebrae") != std::string::npos);
  CHECK(s.find("(the labels fit --convention total_mr)") != std::string::npos);
  CHECK(osteomap::spine_conventions_that_fit(osteomap::label_boxes(taller), taller.grid) ==
        std::vector<LabelConvention>{LabelConvention::TotalMr});
  const auto fit = osteomap::spine_conventions_that_fit(osteomap::label_boxes(tall), tall.grid);
  CHECK(std::find(fit.begin(), fit.end(), LabelConvention::Verse) != fit.end());
  // Single vertebrae of the usual height pass.
  CHECK_NOTHROW(osteomap::require_spine_mask(osteomap::label_boxes(column({20, 21, 22}, 20)),
                                             column({20, 21, 22}, 20).grid, LabelConvention::Verse));
}

TEST_CASE("label checks: a total_mr mask is told that total_mr fits it, not totalseg", "[labels]") {
  // total_mr ids: 18 sacrum, 19 every vertebra, 46/47 left/right back muscles side by side (C5/C4 under
  // totalseg, where every one of these ids has a name too).
  LabelVolume v(Grid::axis_aligned({20, 10, 24}, Vec3(2, 2, 2)));
  for (std::int64_t k = 2; k < 8; ++k)
    for (std::int64_t j = 2; j < 8; ++j) {
      for (std::int64_t i = 1; i < 8; ++i) v.at(i, j, k + 12) = 46;
      for (std::int64_t i = 12; i < 19; ++i) v.at(i, j, k + 12) = 47;
      for (std::int64_t i = 8; i < 12; ++i) v.at(i, j, k + 8) = 19, v.at(i, j, k) = 18;
    }
  const auto boxes = osteomap::label_boxes(v);
  // By names alone totalseg fits (the label-list overload); the order of its "vertebrae" rules it out.
  CHECK(osteomap::spine_conventions_that_fit({18, 19, 46, 47}) ==
        std::vector<LabelConvention>{LabelConvention::TotalSeg});
  CHECK(osteomap::spine_conventions_that_fit(boxes, v.grid) ==
        std::vector<LabelConvention>{LabelConvention::TotalMr});
  const std::string ts =
      message_of([&] { osteomap::require_spine_mask(boxes, v.grid, LabelConvention::TotalSeg); });
  INFO(ts);
  CHECK(ts.find("are not in cranio-caudal order") != std::string::npos);
  CHECK(ts.find("(the labels fit --convention total_mr)") != std::string::npos);
  const std::string vs =
      message_of([&] { osteomap::require_spine_mask(boxes, v.grid, LabelConvention::Verse); });
  INFO(vs);
  CHECK(
      vs.find("labels 46, 47 are not labels of --convention verse (the labels fit --convention total_mr)") !=
      std::string::npos);
  const std::string mr =
      message_of([&] { osteomap::require_spine_mask(boxes, v.grid, LabelConvention::TotalMr); });
  INFO(mr);
  CHECK(mr.find("label 19 holds every vertebra as one label under --convention total_mr") !=
        std::string::npos);
  CHECK(mr.find("the labels fit") == std::string::npos);  // nothing else fits
  // A VerSe column passes, and the same checks as the two calls it replaces.
  const LabelVolume good = column({20, 21, 22});
  CHECK_NOTHROW(osteomap::require_spine_mask(osteomap::label_boxes(good), good.grid, LabelConvention::Verse));
  const LabelVolume bad = column({20, 22, 21});
  const std::string b = message_of(
      [&] { osteomap::require_spine_mask(osteomap::label_boxes(bad), bad.grid, LabelConvention::Verse); });
  CHECK(b.find("labels 21 (L2) and 22 (L3) are not in cranio-caudal order") != std::string::npos);
}

TEST_CASE("label checks: SPINEPS / TPTBox discs and endplates are VerSe labels, not vertebrae", "[labels]") {
  CHECK(osteomap::label_name(105, LabelConvention::Verse) == std::string("C5_disc"));
  CHECK(osteomap::label_name(206, LabelConvention::Verse) == std::string("C6_endplates"));
  CHECK(osteomap::label_name(124, LabelConvention::Verse) == std::string("L5_disc"));
  CHECK(osteomap::label_name(228, LabelConvention::Verse) == std::string("T13_endplates"));
  CHECK_FALSE(osteomap::label_name(126, LabelConvention::Verse).has_value());  // 26 is the sacrum
  CHECK_FALSE(osteomap::label_name(127, LabelConvention::Verse).has_value());
  CHECK_FALSE(osteomap::label_name(100, LabelConvention::Verse).has_value());
  for (int l : {105, 106, 205, 206, 207}) CHECK_FALSE(osteomap::is_vertebra(l, LabelConvention::Verse));
  CHECK_NOTHROW(
      osteomap::require_spine_convention({5, 6, 7, 105, 106, 205, 206, 207}, LabelConvention::Verse));
}

TEST_CASE("label checks: the real total_mr mask and the TPTBox crop (real data)", "[labels][real]") {
  const std::string mr = osteomap::test::shared_file("totalsegmentator/example_seg_mr.nii.gz");
  if (!mr.empty()) {
    const LabelVolume m = osteomap::io::read_labels(mr);
    const osteomap::ImageVolume img(m.grid);
    for (auto conv : {LabelConvention::Verse, LabelConvention::TotalSeg, LabelConvention::TotalMr}) {
      osteomap::SpineOptions o;
      o.convention = conv;
      const std::string msg = message_of([&] { osteomap::analyse_spine(img, m, o); });
      INFO(osteomap::to_string(conv) << ": " << msg);
      CHECK_FALSE(msg.empty());  // never analysed as vertebrae
    }
  }
  const std::string tpt = osteomap::test::shared_file("tptbox_mri/sub-mri_seg-vert_label-6_msk.nii.gz");
  if (!tpt.empty()) {
    // C5 and C7 are cut by the crop, C6 is whole (shared/data/README.md).
    const auto b = osteomap::labels_at_border(osteomap::io::read_labels(tpt));
    CHECK(b.count(5) == 1);
    CHECK(b.count(7) == 1);
    CHECK(b.count(6) == 0);
    // The SPINEPS mask as it is (discs 105/106, endplates 205–207 beside C5–C7) runs under verse: C6 whole
    // and ok, C5 and C7 truncated, the discs and endplates ignored.
    const LabelVolume m = osteomap::io::read_labels(tpt);
    // Why 200 + id is "the endplates around the disc below id": 205 touches C5, C6 and the disc 105.
    std::map<int, int> touches;
    const Grid& g = m.grid;
    for (std::int64_t k = 0; k + 1 < g.nz(); ++k)
      for (std::int64_t j = 0; j + 1 < g.ny(); ++j)
        for (std::int64_t i = 0; i + 1 < g.nx(); ++i) {
          const int a = m.at(i, j, k);
          for (const int b : {m.at(i + 1, j, k), m.at(i, j + 1, k), m.at(i, j, k + 1)}) {
            if (a == 205 && b != 205) ++touches[b];
            if (b == 205 && a != 205) ++touches[a];
          }
        }
    CHECK(touches[5] > 100);
    CHECK(touches[6] > 100);
    CHECK(touches[105] > 100);
    const osteomap::ImageVolume img(m.grid);
    // With the expert subregions as the reference (spine --reference): C6 meets the bar (>= 85 %;
    // bench/README: 90.1 %), and the cut C5 / C7 get a figure only where they have regions.
    osteomap::SpineOptions o;
    o.stability = false;
    const std::string sub = osteomap::test::shared_file("tptbox_mri/sub-mri_seg-subreg_label-6_msk.nii.gz");
    if (!sub.empty()) o.reference = std::make_shared<LabelVolume>(osteomap::io::read_labels(sub));
    const osteomap::SpineAnalysis a = osteomap::analyse_spine(img, m, o);
    CHECK(a.ignored_labels == std::vector<int>{105, 106, 205, 206, 207});
    REQUIRE(a.vertebrae.size() == 3);
    std::map<int, std::string> status;
    for (const auto& vt : a.vertebrae) status[vt.label] = osteomap::to_string(vt.status);
    CHECK(status == std::map<int, std::string>{{5, "truncated"}, {6, "ok"}, {7, "truncated"}});
    if (o.reference) {
      const auto& c6 = a.vertebrae[1];
      REQUIRE(c6.reference_checked);
      CHECK(c6.reference.agreement >= 0.85);
      CHECK(c6.reference.agreement == Approx(0.900).margin(0.005));
    }
  }
}

TEST_CASE("label checks: label_boxes equals a brute-force scan, for any thread count", "[labels]") {
  // Oracle: one voxel at a time, bounds, counts and index sums; runs of equal labels along rows (the fast
  // path) and isolated voxels, labels touching the first and last row and slice.
  LabelVolume v(Grid::axis_aligned({37, 23, 19}, Vec3(0.7, 0.9, 1.3)));
  std::mt19937 rng(7);
  for (std::size_t p = 0; p < v.data.size(); ++p) {
    const unsigned r = rng() % 100;
    v.data[p] = r < 60 ? 0 : r < 90 ? 1 + int((p / 5) % 4) : 5 + int(rng() % 7);
  }
  v.at(0, 0, 0) = 40;
  v.at(36, 22, 18) = 40;
  std::map<int, osteomap::LabelBox> brute;
  for (std::int64_t k = 0; k < v.grid.nz(); ++k)
    for (std::int64_t j = 0; j < v.grid.ny(); ++j)
      for (std::int64_t i = 0; i < v.grid.nx(); ++i)
        if (const int l = v.at(i, j, k)) brute[l].add_run(i, i + 1, j, k);
  for (const int threads : {1, 2, 3}) {
    osteomap::ThreadLimit limit(threads);
    const auto boxes = osteomap::label_boxes(v);
    REQUIRE(boxes.size() == brute.size());
    for (const auto& [l, b] : brute) {
      INFO("label " << l << ", " << threads << " threads");
      REQUIRE(boxes.count(l));
      const osteomap::LabelBox& f = boxes.at(l);
      CHECK(f.lo == b.lo);
      CHECK(f.hi == b.hi);
      CHECK(f.voxels == b.voxels);
      CHECK(f.index_sum == b.index_sum);
    }
  }
  CHECK(osteomap::label_boxes(v).at(40).lo == osteomap::Index3{0, 0, 0});
  CHECK(osteomap::label_boxes(v).at(40).hi == osteomap::Index3{36, 22, 18});
  CHECK(osteomap::label_boxes(v).at(40).index_sum == osteomap::Index3{36, 22, 18});
  CHECK(osteomap::label_box(v, 40).voxels == 2);
  CHECK(osteomap::label_box(v, 40).hi == osteomap::Index3{36, 22, 18});
  CHECK(osteomap::label_box(v, 99).voxels == 0);  // absent: an empty box
}

TEST_CASE("label checks: the vertebra order from label_boxes equals the one from the mask", "[labels]") {
  const LabelVolume good = column({20, 21, 22}), bad = column({20, 22, 21});
  CHECK_NOTHROW(osteomap::require_vertebra_order(osteomap::label_boxes(good), good.grid, {20, 21, 22},
                                                 LabelConvention::Verse));
  const std::string a = message_of([&] {
    osteomap::require_vertebra_order(bad, {20, 21, 22}, LabelConvention::Verse);
  });
  const std::string b = message_of([&] {
    osteomap::require_vertebra_order(osteomap::label_boxes(bad), bad.grid, {20, 21, 22},
                                     LabelConvention::Verse);
  });
  CHECK(!a.empty());
  CHECK(a == b);
}
