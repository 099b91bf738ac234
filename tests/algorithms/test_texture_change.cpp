// texture_change against exact oracles: linear grey-level fields (which Gaussian smoothing and trilinear
// interpolation reproduce exactly) moved by a known rigid motion, a follow-up that differs by a constant, and
// the kept samples counted independently (the baseline bone's voxels, the margin around another bone).
#include <algorithm>
#include <cmath>
#include <vector>

#include "osteomap/algorithms/texture_change.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "support.h"
#include "synthetic_shapes.h"

using osteomap::ImageVolume;
using osteomap::Index3;
using osteomap::LabelVolume;
using osteomap::Mesh;
using osteomap::RigidTransform;
using osteomap::TextureChangeOptions;
using osteomap::Vec3;
using osteomap::VertexIndex;

namespace {

constexpr double kRadius = 8.0;  // the bone: a sphere about the origin (baseline)
constexpr double kSpacing = 0.5;
// The other bone: the voxels with centre x in [9.5, 13] mm (index box below), all y, z within ±12 mm.
constexpr std::int64_t kN = 64;
const Vec3 kOrigin(-16.0, -16.0, -16.0);
constexpr std::int64_t kBoxI0 = 51, kBoxI1 = 58, kBoxJ0 = 8, kBoxJ1 = 56, kBoxK0 = 8, kBoxK1 = 56;

double field(const Vec3& x) {
  return 0.45 + 0.010 * x[0] + 0.006 * x[1] - 0.008 * x[2];
}  // linear, in (0, 1)

struct Case {
  RigidTransform t;  // baseline → follow-up
  osteomap::Grid grid = osteomap::Grid::axis_aligned({kN, kN, kN}, Vec3::Constant(kSpacing), kOrigin);
  LabelVolume bl{grid}, fl{grid};
  ImageVolume bi{grid}, fi{grid};
  Mesh mesh;  // follow-up surface: the sphere moved by t
  double offset = 0.0;
};

bool in_box(std::int64_t i, std::int64_t j, std::int64_t k) {
  return i >= kBoxI0 && i <= kBoxI1 && j >= kBoxJ0 && j <= kBoxJ1 && k >= kBoxK0 && k <= kBoxK1;
}

//! Baseline: the sphere (label 1) and the box (label 2), grey levels field(x). Follow-up: the sphere moved by
//! t, the box where it was, grey levels field(t⁻¹ x) + offset — the same tissue, brighter by `offset`.
Case make_case(double offset) {
  Case c;
  c.t = RigidTransform::about_point(Vec3(0.3, -0.5, 0.8), 0.05, Vec3::Zero(), Vec3(0.6, -0.4, 0.3));
  c.offset = offset;
  const RigidTransform back = c.t.inverse();
  for (std::int64_t k = 0; k < kN; ++k)
    for (std::int64_t j = 0; j < kN; ++j)
      for (std::int64_t i = 0; i < kN; ++i) {
        const Vec3 x = c.grid.to_world(i, j, k);
        const int other = in_box(i, j, k) ? 2 : 0;
        c.bl.at(i, j, k) = x.norm() < kRadius ? 1 : other;
        c.fl.at(i, j, k) = back.apply(x).norm() < kRadius ? 1 : other;
        c.bi.at(i, j, k) = float(field(x));
        c.fi.at(i, j, k) = float(field(back.apply(x)) + offset);
      }
  c.mesh = osteomap::test::star_mesh(20, osteomap::test::sphere_radius(kRadius));
  for (VertexIndex v : c.mesh.vertices()) {
    const auto& p = c.mesh.point(v);
    const Vec3 q = c.t.apply(Vec3(p.x(), p.y(), p.z()));
    c.mesh.point(v) = osteomap::Point3(q[0], q[1], q[2]);
  }
  return c;
}

// Independent re-derivations for the oracle: area-weighted vertex normals, nearest voxels, the box distance.
std::vector<Vec3> normals(const Mesh& m) {
  std::vector<Vec3> n(m.num_vertices(), Vec3::Zero());
  for (auto f : m.faces()) {
    std::vector<Vec3> p;
    std::vector<std::size_t> id;
    for (auto v : vertices_around_face(m.halfedge(f), m)) {
      p.emplace_back(m.point(v).x(), m.point(v).y(), m.point(v).z());
      id.push_back(std::size_t(v));
    }
    const Vec3 fn = (p[1] - p[0]).cross(p[2] - p[0]);
    for (std::size_t i : id) n[i] += fn;
  }
  for (auto& x : n) x.normalize();
  return n;
}

Index3 nearest(const Vec3& p) {
  Index3 r;
  for (int a = 0; a < 3; ++a) r[std::size_t(a)] = std::int64_t(std::llround((p[a] - kOrigin[a]) / kSpacing));
  return r;
}

//! Distance (mm) from voxel centre v to the nearest voxel centre of the box.
double box_distance(const Index3& v) {
  const std::int64_t lo[3] = {kBoxI0, kBoxJ0, kBoxK0}, hi[3] = {kBoxI1, kBoxJ1, kBoxK1};
  double s = 0;
  for (int a = 0; a < 3; ++a) {
    const double d =
        double(std::max<std::int64_t>({0, lo[a] - v[std::size_t(a)], v[std::size_t(a)] - hi[a]}));
    s += d * d;
  }
  return kSpacing * std::sqrt(s);
}

//! Samples the method keeps at each vertex, counted from the definitions in texture_change.h.
std::vector<int> expected_samples(const Case& c, const TextureChangeOptions& o) {
  const std::vector<Vec3> n = normals(c.mesh);
  const RigidTransform back = c.t.inverse();
  std::vector<int> out(c.mesh.num_vertices(), 0);
  for (VertexIndex v : c.mesh.vertices()) {
    const Vec3 p(c.mesh.point(v).x(), c.mesh.point(v).y(), c.mesh.point(v).z());
    for (double t = o.depth_min_mm; t <= o.depth_max_mm + 1e-9; t += o.step_mm) {
      const Vec3 q = p + t * n[std::size_t(v)];
      const Index3 vb = nearest(back.apply(q)), vf = nearest(q);
      const bool bone = c.bl.at(vb[0], vb[1], vb[2]) == 1;
      if (bone && box_distance(vb) > o.other_bone_margin_mm + 1e-9 &&
          box_distance(vf) > o.other_bone_margin_mm + 1e-9)
        ++out[std::size_t(v)];
    }
  }
  return out;
}

}  // namespace

TEST_CASE("texture_change: a constant change of the same tissue, every kept sample counted",
          "[texture_change]") {
  const Case c = make_case(0.05);
  TextureChangeOptions o;  // −1 … 2 mm in 0.25 mm steps, smoothing σ = 1 voxel, margin 1 mm
  const auto r = osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, o);
  const std::vector<int> want = expected_samples(c, o);
  REQUIRE(r.profile_samples == 13);
  int agree = 0, with_values = 0, near_box = 0;
  double worst = 0;
  for (VertexIndex v : c.mesh.vertices()) {
    const std::size_t i = std::size_t(v);
    agree += r.samples[i] == want[i] ? 1 : 0;
    near_box += want[i] < 5 ? 1 : 0;  // the inward samples alone number 4 (t = −1 … −0.25)
    if (want[i] < o.min_samples) {
      CHECK(std::isnan(r.change[i]));
      continue;
    }
    ++with_values;
    // B − F = field(T⁻¹q) − (field(T⁻¹q) + offset) at every kept sample: smoothing and trilinear
    // interpolation reproduce a linear field, so the change is offset·√(kept samples) and the mean −offset.
    worst = std::max(worst, std::abs(r.change[i] - 0.05 * std::sqrt(double(want[i]))));
    CHECK(r.mean[i] == Approx(-0.05).margin(2e-6));
  }
  INFO(agree << " of " << c.mesh.number_of_vertices() << " vertices keep the expected samples; " << near_box
             << " lose some to the other bone; worst change error " << worst);
  CHECK(agree == int(c.mesh.number_of_vertices()));
  CHECK(near_box >
        20);  // the box is 1.5 mm from the sphere: its margin takes samples from the vertices facing it
  CHECK(with_values > int(c.mesh.number_of_vertices()) * 9 / 10);
  CHECK(worst < 1e-5);
  CHECK(r.missing == std::int64_t(c.mesh.number_of_vertices()) - with_values);
}

TEST_CASE("texture_change: the follow-up map undoes a change of gain and offset", "[texture_change]") {
  Case c = make_case(0.0);
  for (float& x : c.fi.data) x = (x - 0.02f) / 1.25f;  // follow-up = (baseline moved − 0.02) / 1.25
  TextureChangeOptions o;
  o.followup_scale = 1.25;
  o.followup_offset = 0.02;
  const auto r = osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, o);
  double worst = 0;
  for (double x : r.change)
    if (std::isfinite(x)) worst = std::max(worst, x);
  CHECK(worst < 2e-5);
  o.followup_scale = 1.0;
  o.followup_offset = 0.0;
  const auto u = osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, o);
  double least = 1e9;
  for (double x : u.change)
    if (std::isfinite(x)) least = std::min(least, x);
  CHECK(least > 0.01);  // without the map every vertex changes
}

TEST_CASE("texture_change: samples outside the baseline bone are not compared", "[texture_change]") {
  // The follow-up shows something else everywhere outside the moved sphere: none of it may enter, since every
  // kept sample's baseline position is in the baseline bone (and the follow-up matches the baseline there).
  Case c = make_case(0.0);
  const RigidTransform back = c.t.inverse();
  for (std::int64_t k = 0; k < kN; ++k)
    for (std::int64_t j = 0; j < kN; ++j)
      for (std::int64_t i = 0; i < kN; ++i)
        if (back.apply(c.grid.to_world(i, j, k)).norm() > kRadius + 3.0) c.fi.at(i, j, k) = 0.95f;
  TextureChangeOptions o;
  o.smoothing_sigma_vox = 0.0;  // a step in the follow-up: smoothing would carry it inward
  o.depth_max_mm = 2.5;         // reaches 2.5 mm outside the surface, where the step is beyond 3 mm
  const auto r = osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, o);
  double worst = 0;
  for (double x : r.change)
    if (std::isfinite(x)) worst = std::max(worst, x);
  CHECK(worst < 2e-5);
}

TEST_CASE("texture_change: the same numbers on one thread, and bad input refused", "[texture_change]") {
  const Case c = make_case(0.03);
  TextureChangeOptions o;
  const auto two = osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, o);
  {
    osteomap::ThreadLimit one(1);
    const auto r1 = osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, o);
    bool same = r1.samples == two.samples;
    for (std::size_t i = 0; i < two.change.size(); ++i)
      same =
          same && (r1.change[i] == two.change[i] || (std::isnan(r1.change[i]) && std::isnan(two.change[i])));
    CHECK(same);
  }
  auto bad = o;
  bad.step_mm = 0;
  CHECK_THROWS_AS(osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, bad),
                  osteomap::InvalidInput);
  bad = o;
  bad.depth_min_mm = 3.0;
  CHECK_THROWS_AS(osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, bad),
                  osteomap::InvalidInput);
  bad = o;
  bad.min_samples = 0;
  CHECK_THROWS_AS(osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, bad),
                  osteomap::InvalidInput);
  bad = o;
  bad.smoothing_sigma_vox = 5.0;
  CHECK_THROWS_AS(osteomap::texture_change(c.mesh, 1, c.t, c.bi, c.bl, c.fi, c.fl, bad),
                  osteomap::InvalidInput);
  const LabelVolume small(osteomap::Grid::axis_aligned({8, 8, 8}, Vec3::Constant(kSpacing), kOrigin));
  CHECK_THROWS_WITH(osteomap::texture_change(c.mesh, 1, c.t, c.bi, small, c.fi, c.fl, o),
                    Catch::Matchers::Contains("different grids"));
  CHECK_THROWS_AS(osteomap::texture_change(Mesh(), 1, c.t, c.bi, c.bl, c.fi, c.fl, o),
                  osteomap::InvalidInput);
}
