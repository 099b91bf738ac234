// Mask noise models and mask agreement (mask_noise.h): exact expectations on small synthetic masks, brute
// force as the oracle (flood fills, point–triangle distances, all-pairs nearest neighbours).
#include <CGAL/squared_distance_3.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <random>
#include <set>

#include "internal/smooth_field.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/mask_noise.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;

namespace {

//! Voxels with |centre − c| ≤ r (world mm) set to `label`.
void paint_ball(LabelVolume& m, const Vec3& c_mm, double r_mm, int label) {
  const Grid& g = m.grid;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        if ((g.to_world(i, j, k) - c_mm).norm() <= r_mm) m.at(i, j, k) = label;
}

void paint_box(LabelVolume& m, const Index3& lo, const Index3& hi, int label) {  // [lo, hi)
  for (std::int64_t k = lo[2]; k < hi[2]; ++k)
    for (std::int64_t j = lo[1]; j < hi[1]; ++j)
      for (std::int64_t i = lo[0]; i < hi[0]; ++i) m.at(i, j, k) = label;
}

//! Two balls of radius 8 voxels whose centres are 14 voxels apart (labels 1 and 2, each voxel to the
//! nearer centre: they touch along a plane) and a small box of label 3 apart, on an anisotropic grid.
LabelVolume two_balls(const Vec3& spacing = Vec3(1.0, 1.1, 0.9)) {
  const Grid g = Grid::axis_aligned({44, 30, 30}, spacing, Vec3(-3.0, 2.0, 1.0));
  LabelVolume m(g, 0);
  const Vec3 c1 = g.to_world(Vec3(14.0, 14.5, 14.5)), c2 = g.to_world(Vec3(28.0, 14.5, 14.5));
  const double r = 8.0 * std::cbrt(g.voxel_volume());
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i) {
        const Vec3 p = g.to_world(i, j, k);
        const double d1 = (p - c1).norm(), d2 = (p - c2).norm();
        if (std::min(d1, d2) <= r) m.at(i, j, k) = d1 <= d2 ? 1 : 2;
      }
  paint_box(m, {38, 2, 2}, {42, 6, 6}, 3);
  return m;
}

std::int64_t count_label(const LabelVolume& m, int label) {
  return std::int64_t(std::count(m.data.begin(), m.data.end(), label));
}

std::int64_t count_diff(const LabelVolume& a, const LabelVolume& b) {
  std::int64_t n = 0;
  for (std::size_t v = 0; v < a.data.size(); ++v) n += a.data[v] != b.data[v];
  return n;
}

const Index3 kFace6[6] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};

//! Connected components of {voxels with in(value)} (6- or 26-connectivity); also returns the component id
//! of every voxel (−1 outside).
template <class In>
int components(const LabelVolume& m, In in, bool conn26, std::vector<int>* ids = nullptr) {
  const Grid& g = m.grid;
  std::vector<int> id(m.data.size(), -1);
  int n = 0;
  for (std::size_t s = 0; s < m.data.size(); ++s) {
    if (!in(m.data[s]) || id[s] >= 0) continue;
    std::deque<std::size_t> q{s};
    id[s] = n;
    while (!q.empty()) {
      const Index3 p = g.index3(std::int64_t(q.front()));
      q.pop_front();
      for (int dk = -1; dk <= 1; ++dk)
        for (int dj = -1; dj <= 1; ++dj)
          for (int di = -1; di <= 1; ++di) {
            const int nz = (di != 0) + (dj != 0) + (dk != 0);
            if (nz == 0 || (!conn26 && nz != 1)) continue;
            const std::int64_t x = p[0] + di, y = p[1] + dj, z = p[2] + dk;
            if (!g.contains(x, y, z)) continue;
            const auto t = std::size_t(g.linear_index(x, y, z));
            if (in(m.data[t]) && id[t] < 0) {
              id[t] = n;
              q.push_back(t);
            }
          }
    }
    ++n;
  }
  if (ids) *ids = std::move(id);
  return n;
}

int label_components(const LabelVolume& m, int label) {
  return components(
      m, [label](std::int32_t v) { return v == label; }, false);
}

//! Brute-force distance (mm) from p to a triangle mesh.
double brute_distance(const Mesh& mesh, const Vec3& p) {
  double best = std::numeric_limits<double>::infinity();
  const Point3 q(p[0], p[1], p[2]);
  for (FaceIndex f : mesh.faces()) {
    std::array<Point3, 3> t;
    int n = 0;
    for (VertexIndex v : mesh.vertices_around_face(mesh.halfedge(f))) t[std::size_t(n++)] = mesh.point(v);
    best = std::min(best, double(CGAL::squared_distance(q, Kernel::Triangle_3(t[0], t[1], t[2]))));
  }
  return std::sqrt(best);
}

MaskNoiseOptions opts(MaskNoiseModel m, double level, std::uint64_t seed = 1) {
  MaskNoiseOptions o;
  o.model = m;
  o.level = level;
  o.seed = seed;
  return o;
}

//! A level of each model that changes the two-ball mask.
double working_level(MaskNoiseModel m) {
  switch (m) {
    case MaskNoiseModel::BoundaryFlips:
      return 0.3;
    case MaskNoiseModel::SurfaceOffset:
      return 0.6;
    case MaskNoiseModel::Dilate6:
    case MaskNoiseModel::Dilate26:
    case MaskNoiseModel::Erode6:
    case MaskNoiseModel::Erode26:
      return 1;
    case MaskNoiseModel::Islands:
      return 2;
    case MaskNoiseModel::Cavities:
      return 2;
    case MaskNoiseModel::SmoothDisplacement:
      return 1.0;
    case MaskNoiseModel::ContactSwaps:
      return 2.0;
    case MaskNoiseModel::SliceDropout:
      return 0.3;
  }
  return 0;
}

bool is_random(MaskNoiseModel m) {
  return m == MaskNoiseModel::BoundaryFlips || m == MaskNoiseModel::Islands ||
         m == MaskNoiseModel::Cavities || m == MaskNoiseModel::SmoothDisplacement ||
         m == MaskNoiseModel::ContactSwaps || m == MaskNoiseModel::SliceDropout;
}

}  // namespace

TEST_CASE("mask noise: names round-trip, every model listed once") {
  const auto all = all_mask_noise_models();
  REQUIRE(all.size() == 11);
  std::set<std::string> names;
  for (MaskNoiseModel m : all) {
    names.insert(to_string(m));
    CHECK(parse_mask_noise_model(to_string(m)) == m);
  }
  CHECK(names.size() == all.size());
  CHECK(std::string(to_string(MaskNoiseModel::SurfaceOffset)) == "surface_offset");
  CHECK_THROWS_AS(parse_mask_noise_model("dilate"), InvalidInput);
}

TEST_CASE("mask noise: level 0 is the identity; the seed alone decides the bytes") {
  const LabelVolume m = two_balls();
  for (MaskNoiseModel model : all_mask_noise_models()) {
    INFO(to_string(model));
    const MaskNoiseResult zero = perturb_mask(m, opts(model, 0.0));
    CHECK(zero.mask.data == m.data);
    CHECK(zero.voxels_changed == 0);

    MaskNoiseOptions o = opts(model, working_level(model), 7);
    const MaskNoiseResult a = perturb_mask(m, o);
    CHECK(a.voxels_changed > 0);
    CHECK(a.voxels_changed == count_diff(a.mask, m));
    CHECK(a.mask.grid.same_as(m.grid, 0.0));
    const MaskNoiseResult b = perturb_mask(m, o);
    CHECK(a.mask.data == b.mask.data);
    o.parallel = false;
    const MaskNoiseResult serial = perturb_mask(m, o);
    CHECK(a.mask.data == serial.mask.data);
    if (is_random(model)) {
      o.seed = 8;
      CHECK(perturb_mask(m, o).mask.data != a.mask.data);
    }
  }
}

TEST_CASE("mask noise: oblique grids, parallel and serial give the same bytes") {
  Mat4 a = Mat4::Identity();
  a.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.4, Vec3(1, 2, 3).normalized()).toRotationMatrix() *
                            Vec3(1.1, 0.8, 1.4).asDiagonal();
  const Grid g({44, 30, 30}, a);
  LabelVolume m(g, 0);
  const LabelVolume ref = two_balls();
  m.data = ref.data;  // the same voxels on a rotated anisotropic grid
  for (MaskNoiseModel model : all_mask_noise_models()) {
    INFO(to_string(model));
    MaskNoiseOptions o = opts(model, working_level(model), 3);
    const MaskNoiseResult p = perturb_mask(m, o);
    o.parallel = false;
    const MaskNoiseResult s = perturb_mask(m, o);
    CHECK(p.voxels_changed > 0);
    CHECK(p.mask.data == s.mask.data);
    CHECK(p.notes == s.notes);
  }
}

TEST_CASE("mask noise: strength in voxels and mm") {
  const LabelVolume m = two_balls(Vec3(0.5, 0.5, 2.0));  // voxel = 1 mm (cube root of 0.5 mm³)
  const double voxel = std::cbrt(0.5);
  auto r = perturb_mask(m, opts(MaskNoiseModel::SurfaceOffset, -0.5));
  CHECK(r.strength_vox == -0.5);
  CHECK(r.strength_mm == Approx(-0.5 * voxel));
  r = perturb_mask(m, opts(MaskNoiseModel::BoundaryFlips, 0.1));
  CHECK(r.strength_vox == 0.0);
  CHECK(r.strength_mm == 0.0);
  MaskNoiseOptions o = opts(MaskNoiseModel::Islands, 1);
  o.blob_radius_vox = 1.0;
  r = perturb_mask(m, o);
  CHECK(r.strength_vox == 1.0);
  CHECK(r.strength_mm == Approx(voxel));
}

TEST_CASE("mask noise: dilation and erosion are exact morphology") {
  const Grid g = Grid::axis_aligned({21, 21, 21}, Vec3(1.0, 2.0, 0.7));
  for (int n = 1; n <= 4; ++n) {
    LabelVolume m(g, 0);
    m.at(10, 10, 10) = 5;
    const auto d6 = perturb_mask(m, opts(MaskNoiseModel::Dilate6, n)).mask;
    const auto d26 = perturb_mask(m, opts(MaskNoiseModel::Dilate26, n)).mask;
    CHECK(count_label(d6, 5) == (2 * n + 1) * (2 * n * n + 2 * n + 3) / 3);
    CHECK(count_label(d26, 5) == (2 * n + 1) * (2 * n + 1) * (2 * n + 1));
    for (std::int64_t k = 0; k < 21; ++k)
      for (std::int64_t j = 0; j < 21; ++j)
        for (std::int64_t i = 0; i < 21; ++i) {
          const std::int64_t l1 = std::abs(i - 10) + std::abs(j - 10) + std::abs(k - 10);
          const std::int64_t linf = std::max({std::abs(i - 10), std::abs(j - 10), std::abs(k - 10)});
          REQUIRE((d6.at(i, j, k) == 5) == (l1 <= n));
          REQUIRE((d26.at(i, j, k) == 5) == (linf <= n));
        }
  }
  SECTION("erosion of a cube by 1 removes one layer; the field of view does not erode") {
    for (int s : {3, 5, 8}) {
      LabelVolume m(g, 0);
      paint_box(m, {5, 5, 5}, {5 + s, 5 + s, 5 + s}, 2);
      for (MaskNoiseModel model : {MaskNoiseModel::Erode6, MaskNoiseModel::Erode26}) {
        const auto e = perturb_mask(m, opts(model, 1)).mask;
        CHECK(count_label(e, 2) == (s - 2) * (s - 2) * (s - 2));
        for (std::int64_t k = 6; k < 4 + s; ++k)
          for (std::int64_t j = 6; j < 4 + s; ++j)
            for (std::int64_t i = 6; i < 4 + s; ++i) CHECK(e.at(i, j, k) == 2);
      }
    }
    LabelVolume m(g, 0);
    paint_box(m, {0, 0, 0}, {6, 6, 6}, 2);  // in the grid's corner
    const auto e = perturb_mask(m, opts(MaskNoiseModel::Erode6, 1)).mask;
    CHECK(count_label(e, 2) == 5 * 5 * 5);
    CHECK(e.at(0, 0, 0) == 2);
    CHECK(e.at(5, 0, 0) == 0);
  }
  SECTION("other labels are never overwritten, unlisted labels never move") {
    LabelVolume m(g, 0);
    paint_box(m, {4, 4, 4}, {10, 10, 10}, 1);
    paint_box(m, {10, 4, 4}, {14, 10, 10}, 2);  // touches label 1 along x
    MaskNoiseOptions o = opts(MaskNoiseModel::Dilate26, 3);
    o.labels = {1};
    const auto d = perturb_mask(m, o).mask;
    for (std::size_t v = 0; v < m.data.size(); ++v) {
      if (m.data[v] == 2) REQUIRE(d.data[v] == 2);
      if (m.data[v] == 1) REQUIRE(d.data[v] == 1);
      if (d.data[v] != m.data[v]) REQUIRE((m.data[v] == 0 && d.data[v] == 1));
    }
    o.model = MaskNoiseModel::Erode6;
    o.level = 1;
    const auto e = perturb_mask(m, o).mask;
    CHECK(count_label(e, 2) == count_label(m, 2));
    CHECK(count_label(e, 1) == 4 * 4 * 4);  // label 2 counts as "not the label": the contact face erodes too
    // Both listed: the contact voxel takes the smaller label.
    LabelVolume two(g, 0);
    two.at(8, 10, 10) = 3;
    two.at(12, 10, 10) = 4;
    const auto d2 = perturb_mask(two, opts(MaskNoiseModel::Dilate6, 2)).mask;
    CHECK(d2.at(10, 10, 10) == 3);
    CHECK(count_label(d2, 3) + count_label(d2, 4) == 2 * 25 - 1);
  }
}

TEST_CASE("mask noise: SurfaceOffset on a digital ball is an exact signed-distance threshold") {
  Mat4 oblique = Mat4::Identity();  // 0.9 × 0.9 × 1.2 mm, rotated by 30° about z and 10° about x
  oblique.topLeftCorner<3, 3>() =
      (Eigen::AngleAxisd(M_PI / 6, Vec3::UnitZ()) * Eigen::AngleAxisd(M_PI / 18, Vec3::UnitX()))
          .toRotationMatrix() *
      Vec3(0.9, 0.9, 1.2).asDiagonal();
  oblique.topRightCorner<3, 1>() = Vec3(-12.0, 4.0, 30.0);
  for (const Grid& g : {Grid::axis_aligned({34, 34, 20}, Vec3(1.0, 1.0, 1.0)),
                        Grid::axis_aligned({34, 34, 20}, Vec3(0.8, 0.8, 1.6)), Grid({34, 34, 20}, oblique)}) {
    const Vec3 spacing = g.spacing();
    INFO("spacing " << spacing.transpose() << ", linear part\n" << g.linear());
    const double voxel = std::cbrt(g.voxel_volume());
    const double r = 7.0 * voxel;
    LabelVolume m(g, 0);
    const Vec3 c = g.to_world(Vec3(16.6, 16.8, 9.7));
    paint_ball(m, c, r, 1);
    const auto surf = extract_surfaces(m);
    const Mesh& mesh = *surf.surfaces.front().mesh;

    std::vector<double> deltas{-1.0, -0.8, -0.6, -0.4, -0.2, 0.2, 0.4, 0.6, 0.8, 1.0, 1.5};
    std::vector<LabelVolume> out;
    for (double d : deltas) out.push_back(perturb_mask(m, opts(MaskNoiseModel::SurfaceOffset, d)).mask);
    std::set<std::vector<std::int32_t>> distinct_positive;
    for (std::size_t n = 0; n < deltas.size(); ++n) {
      const double d = deltas[n];
      INFO("delta " << d);
      if (d > 0 && d < 1) distinct_positive.insert(out[n].data);
      // Exact threshold: a changed voxel's brute-force distance is below |δ| voxel; an unchanged voxel near
      // the surface is beyond it.
      for (std::size_t v = 0; v < m.data.size(); ++v) {
        const Index3 p = g.index3(std::int64_t(v));
        const Vec3 w = g.to_world(p[0], p[1], p[2]);
        if (std::abs((w - c).norm() - r) > std::abs(d) * voxel + 2.0 * spacing.maxCoeff()) continue;
        const double dist = brute_distance(mesh, w);
        const bool changed = out[n].data[v] != m.data[v];
        const bool should =
            d > 0 ? (m.data[v] == 0 && dist < d * voxel) : (m.data[v] == 1 && dist <= -d * voxel);
        INFO("voxel " << p[0] << " " << p[1] << " " << p[2] << " value " << m.data[v] << " -> "
                      << out[n].data[v] << " dist " << dist);
        if (std::abs(dist - std::abs(d) * voxel) > 1e-9) REQUIRE(changed == should);
      }
      // Monotone: a larger δ gives a superset.
      if (n > 0)
        for (std::size_t v = 0; v < m.data.size(); ++v)
          if (out[n - 1].data[v] == 1) REQUIRE(out[n].data[v] == 1);
      // Volume: the count of the offset ball ≈ 4/3 π (R + δ)³ (voxels); the digital ball's own count and the
      // smoothed surface deviate from the sphere by a fraction of a voxel shell: 4π (R+δ)² · 0.25 voxels.
      const double rr = 7.0 + d;
      const double expected = 4.0 / 3.0 * M_PI * rr * rr * rr, shell = 4.0 * M_PI * rr * rr;
      CHECK(std::abs(double(count_label(out[n], 1)) - expected) < 0.25 * shell);
    }
    CHECK(distinct_positive.size() >= 4);
  }
}

TEST_CASE("mask noise: SurfaceOffset grows into background only, the nearer label wins") {
  const LabelVolume m = two_balls();
  const auto r = perturb_mask(m, opts(MaskNoiseModel::SurfaceOffset, 2.0)).mask;
  for (std::size_t v = 0; v < m.data.size(); ++v)
    if (m.data[v] != 0) REQUIRE(r.data[v] == m.data[v]);
  CHECK(count_label(r, 3) > count_label(m, 3));
  MaskNoiseOptions o = opts(MaskNoiseModel::SurfaceOffset, -1.0);
  o.labels = {2};
  const auto s = perturb_mask(m, o).mask;
  for (std::size_t v = 0; v < m.data.size(); ++v)
    if (m.data[v] != 2) REQUIRE(s.data[v] == m.data[v]);
  CHECK(count_label(s, 2) < count_label(m, 2));
}

TEST_CASE("mask noise: islands add exactly n components, cavities are closed") {
  const LabelVolume m = two_balls();
  for (int n : {1, 3, 6}) {
    INFO("n = " << n);
    MaskNoiseOptions o = opts(MaskNoiseModel::Islands, n, 3);
    o.labels = {1, 2};
    const MaskNoiseResult r = perturb_mask(m, o);
    CHECK(r.notes.empty());
    CHECK(label_components(r.mask, 1) == 1 + n);
    CHECK(label_components(r.mask, 2) == 1 + n);
    CHECK(label_components(r.mask, 3) == 1);
    for (std::size_t v = 0; v < m.data.size(); ++v)
      if (r.mask.data[v] != m.data[v]) REQUIRE(m.data[v] == 0);

    o.model = MaskNoiseModel::Cavities;
    const MaskNoiseResult c = perturb_mask(m, o);
    CHECK(c.notes.empty());
    for (std::size_t v = 0; v < m.data.size(); ++v)
      if (c.mask.data[v] != m.data[v]) REQUIRE((m.data[v] != 0 && c.mask.data[v] == 0));
    // Background components (26-connected, as the surfaces separate them): the outside plus one per cavity,
    // and the flood fill from the border reaches no cavity voxel.
    std::vector<int> ids;
    const int bg = components(
        c.mask, [](std::int32_t v) { return v == 0; }, true, &ids);
    CHECK(bg == 1 + 2 * n);
    const int outside = ids[0];  // voxel (0,0,0) is background
    for (std::size_t v = 0; v < m.data.size(); ++v)
      if (c.mask.data[v] != m.data[v]) REQUIRE(ids[v] != outside);
    CHECK(label_components(c.mask, 1) == 1);
  }
  SECTION("no room: fewer, and the result says so") {
    MaskNoiseOptions o = opts(MaskNoiseModel::Cavities, 2);
    o.labels = {3};  // a 4×4×4 box has no interior voxel 1.5 voxels deep
    const MaskNoiseResult c = perturb_mask(m, o);
    CHECK(c.voxels_changed == 0);
    REQUIRE(c.notes.size() == 1);
    CHECK(c.notes[0] == "label 3: 0 of 2 cavities placed: no room");
  }
}

TEST_CASE("mask noise: boundary flips change boundary voxels only, with probability p") {
  const LabelVolume m = two_balls();
  const Grid& g = m.grid;
  // Boundary voxels: a voxel with a 6-neighbour of another value where one of the two is label 1 or 2
  // (label 3 unlisted).
  MaskNoiseOptions o = opts(MaskNoiseModel::BoundaryFlips, 0.25, 11);
  o.labels = {1, 2};
  std::vector<char> boundary(m.data.size(), 0);
  std::int64_t nb = 0;
  for (std::size_t v = 0; v < m.data.size(); ++v) {
    const Index3 p = g.index3(std::int64_t(v));
    const int a = m.data[v];
    if (a == 3) continue;
    for (const Index3& d : kFace6) {
      const std::int64_t x = p[0] + d[0], y = p[1] + d[1], z = p[2] + d[2];
      if (!g.contains(x, y, z)) continue;
      const int b = m.at(x, y, z);
      if (b != a && b != 3) boundary[v] = 1;
    }
    nb += boundary[v];
  }
  for (double p : {0.05, 0.25, 0.6}) {
    o.level = p;
    const MaskNoiseResult r = perturb_mask(m, o);
    std::int64_t changed = 0;
    for (std::size_t v = 0; v < m.data.size(); ++v) {
      if (r.mask.data[v] == m.data[v]) continue;
      REQUIRE(boundary[v]);
      // The new value is one of the voxel's differing 6-neighbours.
      const Index3 q = g.index3(std::int64_t(v));
      bool from_neighbour = false;
      for (const Index3& d : kFace6)
        if (g.contains(q[0] + d[0], q[1] + d[1], q[2] + d[2]) &&
            m.at(q[0] + d[0], q[1] + d[1], q[2] + d[2]) == r.mask.data[v])
          from_neighbour = true;
      REQUIRE(from_neighbour);
      ++changed;
    }
    // Binomial: within 5 standard deviations.
    const double sd = std::sqrt(double(nb) * p * (1 - p));
    CHECK(std::abs(double(changed) - p * double(nb)) < 5.0 * sd);
    CHECK(r.voxels_changed == changed);
  }
}

TEST_CASE("mask noise: contact swaps stay between the touching labels, within d of the contact") {
  const LabelVolume m = two_balls();
  const Grid& g = m.grid;
  const double voxel = std::cbrt(g.voxel_volume());
  // The contact faces: midpoints of 6-adjacent voxel centres of labels 1 and 2.
  std::vector<Vec3> faces;
  for (std::size_t v = 0; v < m.data.size(); ++v) {
    if (m.data[v] != 1) continue;
    const Index3 p = g.index3(std::int64_t(v));
    for (const Index3& d : kFace6)
      if (g.contains(p[0] + d[0], p[1] + d[1], p[2] + d[2]) &&
          m.at(p[0] + d[0], p[1] + d[1], p[2] + d[2]) == 2)
        faces.push_back(0.5 *
                        (g.to_world(p[0], p[1], p[2]) + g.to_world(p[0] + d[0], p[1] + d[1], p[2] + d[2])));
  }
  REQUIRE(!faces.empty());
  for (double d : {1.0, 2.5}) {
    const MaskNoiseResult r = perturb_mask(m, opts(MaskNoiseModel::ContactSwaps, d, 5));
    std::int64_t eligible = 0, changed = 0;
    for (std::size_t v = 0; v < m.data.size(); ++v) {
      const int a = m.data[v];
      const Index3 p = g.index3(std::int64_t(v));
      double near = std::numeric_limits<double>::infinity();
      if (a == 1 || a == 2)
        for (const Vec3& q : faces) near = std::min(near, (g.to_world(p[0], p[1], p[2]) - q).norm());
      const bool can = near <= d * voxel;
      eligible += can;
      if (r.mask.data[v] != a) {
        REQUIRE(can);
        REQUIRE(r.mask.data[v] == 3 - a);
        ++changed;
      }
    }
    const double sd = std::sqrt(double(eligible) * 0.25);
    CHECK(std::abs(double(changed) - 0.5 * double(eligible)) < 5.0 * sd);
    CHECK(changed > 0);
  }
  // Labels that touch nothing: no change.
  MaskNoiseOptions o = opts(MaskNoiseModel::ContactSwaps, 3.0);
  o.labels = {1, 3};
  CHECK(perturb_mask(m, o).voxels_changed == 0);
}

TEST_CASE("mask noise: slice drop-outs remove whole slices along the largest-spacing axis") {
  for (int axis : {0, 1, 2}) {
    Vec3 sp(0.7, 0.7, 0.7);
    sp[axis] = 2.5;
    const Grid g = Grid::axis_aligned({60, 50, 40}, sp);
    CHECK(slice_dropout_axis(g) == axis);
    LabelVolume m(g, 0);
    paint_box(m, {0, 0, 0}, {60, 50, 40}, 4);  // every slice holds the label
    m.at(3, 3, 3) = 9;
    MaskNoiseOptions o = opts(MaskNoiseModel::SliceDropout, 0.3, 2);
    o.labels = {4};
    const MaskNoiseResult r = perturb_mask(m, o);
    const std::int64_t ns = g.dims()[std::size_t(axis)];
    int dropped = 0;
    for (std::int64_t s = 0; s < ns; ++s) {
      std::int64_t zeros = 0, total = 0;
      for (std::size_t v = 0; v < m.data.size(); ++v) {
        const Index3 p = g.index3(std::int64_t(v));
        if (p[std::size_t(axis)] != s || m.data[v] != 4) continue;
        ++total;
        zeros += r.mask.data[v] == 0;
      }
      REQUIRE((zeros == 0 || zeros == total));  // whole slices
      dropped += zeros == total;
    }
    CHECK(r.mask.at(3, 3, 3) == 9);  // unlisted label kept
    const double sd = std::sqrt(double(ns) * 0.3 * 0.7);
    CHECK(std::abs(dropped - 0.3 * double(ns)) < 4.0 * sd);
    CHECK(dropped > 0);
  }
  CHECK(slice_dropout_axis(Grid::axis_aligned({4, 4, 4}, Vec3(1, 1, 1))) == 2);
  CHECK(slice_dropout_axis(Grid::axis_aligned({4, 4, 4}, Vec3(2, 2, 1))) == 1);
}

TEST_CASE("mask noise: smooth displacement stays within A voxels of the surface; its field is smooth") {
  const LabelVolume m = two_balls(Vec3(0.9, 0.9, 1.3));
  const Grid& g = m.grid;
  const double voxel = std::cbrt(g.voxel_volume());
  MaskNoiseOptions o = opts(MaskNoiseModel::SmoothDisplacement, 1.5, 4);
  o.labels = {1};
  o.wavelength_mm = 15.0;
  const MaskNoiseResult r = perturb_mask(m, o);
  const auto surf = extract_surfaces(m, [] {
    ExtractSurfacesOptions e;
    e.labels = {1};
    return e;
  }());
  const Mesh& mesh = *surf.surfaces.front().mesh;
  int grew = 0, shrank = 0;
  for (std::size_t v = 0; v < m.data.size(); ++v) {
    if (r.mask.data[v] == m.data[v]) continue;
    const Index3 p = g.index3(std::int64_t(v));
    REQUIRE(brute_distance(mesh, g.to_world(p[0], p[1], p[2])) <= 1.5 * voxel + 1e-9);
    REQUIRE(((m.data[v] == 0 && r.mask.data[v] == 1) || (m.data[v] == 1 && r.mask.data[v] == 0)));
    (m.data[v] == 0 ? grew : shrank)++;
  }
  CHECK(grew > 0);
  CHECK(shrank > 0);

  const internal::SmoothField f(g, 4, 99, 8, 15.0, true);
  double mx = 0.0;
  const double lip = f.lipschitz_per_mm();
  double amp_sum = 0.0;
  for (double a : f.amplitudes()) amp_sum += a;
  CHECK(lip <= 2.0 * M_PI / 15.0 * amp_sum / f.max_abs_raw() * (1 + 1e-12));
  for (const Vec3& k : f.wave_vectors())
    CHECK(2.0 * M_PI / k.norm() >= 15.0 * (1 - 1e-12));  // wavelength ≥ λ
  const Vec3 sp = g.spacing();
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i) {
        const double v = f.value(i, j, k);
        mx = std::max(mx, std::abs(v));
        REQUIRE(std::abs(v) <= 1.0);
        if (i + 1 < g.nx()) REQUIRE(std::abs(f.value(i + 1, j, k) - v) <= lip * sp[0] + 1e-12);
        if (j + 1 < g.ny()) REQUIRE(std::abs(f.value(i, j + 1, k) - v) <= lip * sp[1] + 1e-12);
        if (k + 1 < g.nz()) REQUIRE(std::abs(f.value(i, j, k + 1) - v) <= lip * sp[2] + 1e-12);
      }
  CHECK(mx == 1.0);
  // raw() (one voxel) and the row evaluation behind the maximum give the same bits.
  std::vector<std::complex<double>> row;
  for (std::int64_t k = 0; k < g.nz(); k += 7)
    for (std::int64_t j = 0; j < g.ny(); j += 5) {
      f.row_factors(j, k, row);
      for (std::int64_t i = 0; i < g.nx(); ++i) REQUIRE(f.raw_with(row, i) == f.raw(i, j, k));
    }
  // The tables reproduce a cosine of wave vector k in world mm: raw(x + s) + raw(x − s) = 2 cos(k·s) raw(x)
  // for a one-mode field and any voxel step s.
  const internal::SmoothField one(g, 4, 99, 1, 15.0, false);
  const Vec3 k0 = one.wave_vectors()[0];
  for (int ax = 0; ax < 3; ++ax) {
    Index3 e{0, 0, 0};
    e[std::size_t(ax)] = 1;
    const Vec3 step = g.linear().col(ax);
    for (std::int64_t t = 1; t < 8; ++t) {
      const Index3 c{5 + t * (ax == 1), 7 + t * (ax == 2), 3 + t * (ax == 0)};
      const double lhs =
          one.raw(c[0] + e[0], c[1] + e[1], c[2] + e[2]) + one.raw(c[0] - e[0], c[1] - e[1], c[2] - e[2]);
      CHECK(lhs == Approx(2.0 * std::cos(k0.dot(step)) * one.raw(c[0], c[1], c[2])).margin(1e-12));
    }
  }
}

TEST_CASE("mask agreement: Dice, Hausdorff and mean distance against brute force") {
  std::mt19937_64 rng(17);
  const Grid g = Grid::axis_aligned({14, 12, 10}, Vec3(0.7, 1.1, 1.9), Vec3(3, -2, 5));
  for (int trial = 0; trial < 6; ++trial) {
    LabelVolume a(g, 0), b(g, 0);
    for (std::size_t v = 0; v < a.data.size(); ++v) {
      a.data[v] = rng() % 3 == 0 ? 1 : 0;
      b.data[v] = rng() % 4 == 0 ? 1 : int(rng() % 2) * 2;
    }
    if (trial == 5) b = a;
    const MaskAgreement r = mask_agreement(a, b, 1);
    // Brute force.
    auto boundary = [&](const LabelVolume& m) {
      std::vector<Vec3> out;
      for (std::size_t v = 0; v < m.data.size(); ++v) {
        if (m.data[v] != 1) continue;
        const Index3 p = g.index3(std::int64_t(v));
        bool bd = false;
        for (const Index3& d : kFace6)
          if (!g.contains(p[0] + d[0], p[1] + d[1], p[2] + d[2]) ||
              m.at(p[0] + d[0], p[1] + d[1], p[2] + d[2]) != 1)
            bd = true;
        if (bd) out.push_back(g.to_world(p[0], p[1], p[2]));
      }
      return out;
    };
    const auto ba = boundary(a), bb = boundary(b);
    std::int64_t na = 0, nb = 0, both = 0;
    for (std::size_t v = 0; v < a.data.size(); ++v) {
      na += a.data[v] == 1;
      nb += b.data[v] == 1;
      both += a.data[v] == 1 && b.data[v] == 1;
    }
    double hd = 0.0, sum = 0.0;
    auto directed = [&](const std::vector<Vec3>& from, const std::vector<Vec3>& to) {
      for (const Vec3& p : from) {
        double best = std::numeric_limits<double>::infinity();
        for (const Vec3& q : to) best = std::min(best, (p - q).norm());
        hd = std::max(hd, best);
        sum += best;
      }
    };
    directed(ba, bb);
    directed(bb, ba);
    CHECK(r.voxels_a == na);
    CHECK(r.voxels_b == nb);
    CHECK(r.boundary_voxels_a == std::int64_t(ba.size()));
    CHECK(r.dice == Approx(2.0 * double(both) / double(na + nb)).epsilon(1e-14));
    CHECK(r.hausdorff_mm == hd);
    CHECK(r.mean_surface_distance_mm == Approx(sum / double(ba.size() + bb.size())).epsilon(1e-12));
    if (trial == 5) {
      CHECK(r.dice == 1.0);
      CHECK(r.hausdorff_mm == 0.0);
    }
  }
  SECTION("empty sets and shifted balls") {
    LabelVolume a(g, 0), b(g, 0);
    auto r = mask_agreement(a, b, 1);
    CHECK(r.dice == 1.0);
    CHECK(r.hausdorff_mm == 0.0);
    a.at(3, 3, 3) = 1;
    r = mask_agreement(a, b, 1);
    CHECK(r.dice == 0.0);
    CHECK(std::isinf(r.hausdorff_mm));
    CHECK(std::isinf(r.mean_surface_distance_mm));
    b.at(5, 3, 3) = 1;  // two voxels 2 · 0.7 mm apart
    r = mask_agreement(a, b, 1);
    CHECK(r.dice == 0.0);
    CHECK(r.hausdorff_mm == Approx(1.4));
    CHECK(r.mean_surface_distance_mm == Approx(1.4));
  }
  SECTION("different grids are refused") {
    LabelVolume a(g, 0), b(Grid::axis_aligned({14, 12, 11}, Vec3(0.7, 1.1, 1.9)), 0);
    CHECK_THROWS_AS(mask_agreement(a, b, 1), InvalidInput);
  }
}

TEST_CASE("mask noise: bad inputs are refused with the model and the level") {
  const LabelVolume m = two_balls();
  auto refused = [&](const MaskNoiseOptions& o, const std::string& part) {
    INFO(to_string(o.model) << " level " << o.level);
    try {
      perturb_mask(m, o);
      FAIL("not refused");
    } catch (const InvalidInput& e) {
      const std::string w = e.what();
      CHECK(w.find(part) != std::string::npos);
      CHECK(w.find('\n') == std::string::npos);
    }
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  refused(opts(MaskNoiseModel::BoundaryFlips, 1.5), "boundary_flips: level 1.5");
  refused(opts(MaskNoiseModel::BoundaryFlips, -0.1), "boundary_flips: level -0.1");
  refused(opts(MaskNoiseModel::SliceDropout, 2), "slice_dropout: level 2");
  refused(opts(MaskNoiseModel::SurfaceOffset, 10.5), "surface_offset: level 10.5");
  refused(opts(MaskNoiseModel::SurfaceOffset, nan), "surface_offset: level nan");
  refused(opts(MaskNoiseModel::Dilate6, 1.5), "dilate6: level 1.5");
  refused(opts(MaskNoiseModel::Erode26, -1), "erode26: level -1");
  refused(opts(MaskNoiseModel::Islands, -2), "islands: level -2");
  refused(opts(MaskNoiseModel::Cavities, 0.5), "cavities: level 0.5");
  refused(opts(MaskNoiseModel::SmoothDisplacement, -1), "smooth_displacement: level -1");
  refused(opts(MaskNoiseModel::ContactSwaps, 11), "contact_swaps: level 11");
  MaskNoiseOptions o = opts(MaskNoiseModel::Islands, 1);
  o.blob_radius_vox = 0;
  refused(o, "blob_radius_vox");
  o.blob_radius_vox = 1.5;
  o.shell_vox = -1;
  refused(o, "shell_vox");
  o = opts(MaskNoiseModel::SmoothDisplacement, 1);
  o.wavelength_mm = 0;
  refused(o, "wavelength_mm");
  o.wavelength_mm = 20;
  o.field_modes = 0;
  refused(o, "field_modes");
  o = opts(MaskNoiseModel::Dilate6, 1);
  o.labels = {1, 7};
  refused(o, "label 7");
  o.labels = {0};
  refused(o, "label 0");
  CHECK_THROWS_AS(perturb_mask(LabelVolume(m.grid, 0), opts(MaskNoiseModel::Dilate6, 1)), InvalidInput);
  CHECK_THROWS_AS(perturb_mask(LabelVolume(), opts(MaskNoiseModel::Dilate6, 1)), InvalidInput);
}

namespace {

//! Invariants of every model on one real mask (listed labels; empty = all).
void real_mask_invariants(const char* file, const std::vector<int>& listed) {
  const std::string path = test::shared_file(file);
  if (path.empty()) return;
  INFO(file);
  const LabelVolume m = io::read_labels(path);
  const std::vector<int> labels = listed.empty() ? labels_present(m) : listed;
  std::map<int, int> comps;
  for (int l : labels) comps[l] = label_components(m, l);
  for (MaskNoiseModel model : all_mask_noise_models()) {
    INFO(to_string(model));
    MaskNoiseOptions o = opts(model, working_level(model), 5);
    o.labels = listed;
    CHECK(perturb_mask(m, opts(model, 0.0)).mask.data == m.data);
    const MaskNoiseResult r = perturb_mask(m, o);
    o.parallel = false;
    CHECK(perturb_mask(m, o).mask.data == r.mask.data);
    CHECK(r.voxels_changed == count_diff(r.mask, m));
    // Only listed labels and background change.
    for (std::size_t v = 0; v < m.data.size(); ++v)
      if (r.mask.data[v] != m.data[v]) {
        const bool a = m.data[v] == 0 || std::count(labels.begin(), labels.end(), m.data[v]);
        const bool b = r.mask.data[v] == 0 || std::count(labels.begin(), labels.end(), r.mask.data[v]);
        REQUIRE((a && b));
      }
    if (model == MaskNoiseModel::Islands)
      for (int l : labels) {
        const bool full = std::none_of(r.notes.begin(), r.notes.end(), [&](const std::string& n) {
          return n.rfind("label " + std::to_string(l) + ":", 0) == 0;
        });
        if (full) CHECK(label_components(r.mask, l) == comps[l] + 2);
      }
    if (model == MaskNoiseModel::Cavities) {
      const int bg0 = components(
          m, [](std::int32_t v) { return v == 0; }, true);
      const int bg = components(
          r.mask, [](std::int32_t v) { return v == 0; }, true);
      // Every placed cavity is a new background component.
      std::int64_t placed = 2 * std::int64_t(labels.size());
      for (const std::string& n : r.notes) placed -= 2 - std::stoi(n.substr(n.find(": ") + 2));
      CHECK(bg == bg0 + placed);
    }
    if (model == MaskNoiseModel::SurfaceOffset)
      for (std::size_t v = 0; v < m.data.size(); ++v)
        if (r.mask.data[v] != m.data[v]) REQUIRE(m.data[v] == 0);  // δ > 0 grows into background only
  }
}

}  // namespace

TEST_CASE("mask noise on real masks: TotalSegmentator 3 mm vertebrae (touching)", "[realdata][mask_noise]") {
  real_mask_invariants("totalsegmentator/example_ct_vertebrae.nii.gz", {});
}
TEST_CASE("mask noise on real masks: DICOM grid 0.98 x 0.98 x 2 mm LAS, T12 and T11",
          "[realdata][mask_noise]") {
  real_mask_invariants("totalsegmentator/example_seg_dicom.nii.gz", {32, 33});
}
TEST_CASE("mask noise on real masks: VerSe 1 x 1 x 2 mm PIR oblique, float64", "[realdata][mask_noise]") {
  real_mask_invariants("verse/sub-verse004_seg-vert_msk.nii.gz", {});
}
