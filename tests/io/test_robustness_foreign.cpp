// The foreign meshes of the robustness benchmark (robustness.h MeshDefect, robustness_job.h
// map_mesh_transport) and its reference regions, against exact oracles.
//
// Oracle: the layered ball of tests/algorithms/layered_ball.h. (ΔHU compares with a barycentric mix of the
// clean vertices' values: equal values mix to the same value up to rounding, hence the 1e-9 margins.) Every
// vertex of a marching-cubes surface of the ball — smoothed or raw — has its nearest inside voxel in layer −1
// and its nearest outside voxel in layer +1, so with one grey level per layer the internal and external
// values are exact on every surface the defects leave closed, and the raw surface's vertices all lie halfway
// between two voxel centres (one inside, one outside): every euclidean lookup is a tie, which the `inside`
// tie rule breaks to layer −1.
#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <set>
#include <string>
#include <tuple>

#include "algorithms/layered_ball.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/robustness.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/robustness_job.h"

using namespace osteomap;
using namespace osteomap::test;

namespace {

using Key = std::tuple<int, std::string, std::string>;
std::map<Key, double> rows_of(const RobustnessResult& r, const std::string& model, double level,
                              const std::string& inside) {
  std::map<Key, double> out;
  for (const auto& row : r.rows)
    if (row.model == model && row.level == level && row.inside == inside)
      out[{row.label, row.criterion, row.metric}] = row.value;
  return out;
}

const RobustnessRun& run_of(const RobustnessResult& r, const std::string& model, InsideMethod inside) {
  for (const auto& run : r.runs)
    if (run.model == model && run.inside == inside) return run;
  FAIL("no run " << model);
  throw 0;
}

bool any_note_contains(const RobustnessRun& run, const std::string& text) {
  for (const auto& n : run.notes)
    if (n.find(text) != std::string::npos) return true;
  return false;
}

const std::map<int, float> kLayers{{-3, 1000}, {-2, 1000}, {-1, 1000}, {1, 0}, {2, 300}, {3, 300}};

RobustnessOptions foreign(std::vector<MeshDefectSweep> defects) {
  RobustnessOptions o;
  o.sweeps.clear();
  o.mesh_defects = std::move(defects);
  o.mesh_transport = io::map_mesh_transport();
  o.criteria = {MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External};
  o.map.euclidean_ties = EuclideanTies::Inside;
  o.inside_methods = {InsideMethod::Exact, InsideMethod::Winding};
  return o;
}

Mesh ball_surface() {
  return *extract_surfaces(ball()).surfaces.at(0).mesh;
}

}  // namespace

TEST_CASE("make_defective_soup: cut, flipped and inverted faces are exactly the ones the defect names",
          "[robustness][foreign]") {
  const Mesh m = ball_surface();
  std::vector<std::array<Vec3, 3>> tri;  // the surface's outward triangles
  for (FaceIndex f : m.faces()) {
    std::array<Vec3, 3> t;
    int i = 0;
    for (VertexIndex v : vertices_around_face(m.halfedge(f), m)) {
      const Point3& p = m.point(v);
      t[std::size_t(i++)] = Vec3(p.x(), p.y(), p.z());
    }
    tri.push_back(t);
  }
  auto soup_tri = [](const TriangleSoup& s, std::size_t f) {
    return std::array<Vec3, 3>{s.points[std::size_t(s.triangles[f][0])],
                               s.points[std::size_t(s.triangles[f][1])],
                               s.points[std::size_t(s.triangles[f][2])]};
  };
  auto same_cycle = [](const std::array<Vec3, 3>& a, const std::array<Vec3, 3>& b) {
    for (int r = 0; r < 3; ++r)
      if (a[0] == b[std::size_t(r)] && a[1] == b[std::size_t((r + 1) % 3)] &&
          a[2] == b[std::size_t((r + 2) % 3)])
        return true;
    return false;
  };
  auto reversed = [](std::array<Vec3, 3> t) {
    std::swap(t[1], t[2]);
    return t;
  };

  SECTION("inverted: every face reversed, every point kept") {
    const TriangleSoup s = make_defective_soup(m, MeshDefect::Inverted, 1.0, 1);
    REQUIRE(s.triangles.size() == tri.size());
    CHECK(s.points.size() == m.number_of_vertices());
    for (std::size_t f = 0; f < tri.size(); ++f) CHECK(same_cycle(soup_tri(s, f), reversed(tri[f])));
  }
  SECTION("flipped faces: a seeded fraction, the same faces for the same seed") {
    const TriangleSoup s1 = make_defective_soup(m, MeshDefect::FlippedFaces, 0.1, 7);
    const TriangleSoup s2 = make_defective_soup(m, MeshDefect::FlippedFaces, 0.1, 7);
    const TriangleSoup s3 = make_defective_soup(m, MeshDefect::FlippedFaces, 0.1, 8);
    REQUIRE(s1.triangles.size() == tri.size());
    std::size_t flipped = 0, differ = 0;
    for (std::size_t f = 0; f < tri.size(); ++f) {
      const bool fl = same_cycle(soup_tri(s1, f), reversed(tri[f]));
      CHECK((fl || same_cycle(soup_tri(s1, f), tri[f])));
      flipped += fl;
      CHECK(s1.triangles[f] == s2.triangles[f]);
      differ += s1.triangles[f] != s3.triangles[f];
    }
    // Binomial(n, 0.1): within 5 standard deviations.
    const double n = double(tri.size()), sd = std::sqrt(n * 0.1 * 0.9);
    CHECK(std::abs(double(flipped) - 0.1 * n) < 5 * sd);
    CHECK(differ > 0);
  }
  SECTION("cut open: exactly the faces whose centroid lies in the top fraction of the longest extent") {
    Vec3 lo = Vec3::Constant(1e300), hi = -lo;
    for (const auto& t : tri)
      for (const Vec3& p : t) {
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
      }
    int axis = 0;  // the ball's extents tie: the first longest axis
    for (int d = 1; d < 3; ++d)
      if (hi[d] - lo[d] > hi[axis] - lo[axis]) axis = d;
    const double cut = hi[axis] - 0.2 * (hi[axis] - lo[axis]);
    std::size_t kept = 0;
    std::set<std::tuple<double, double, double>> used;
    for (const auto& t : tri)
      if ((t[0][axis] + t[1][axis] + t[2][axis]) / 3.0 <= cut) {
        ++kept;
        for (const Vec3& p : t) used.insert({p[0], p[1], p[2]});
      }
    const TriangleSoup s = make_defective_soup(m, MeshDefect::CutOpen, 0.2, 1);
    CHECK(s.triangles.size() == kept);
    CHECK(kept < tri.size());
    CHECK(s.points.size() == used.size());  // the unreferenced points are dropped
    for (std::size_t f = 0; f < s.triangles.size(); ++f) {
      const auto t = soup_tri(s, f);
      CHECK((t[0][axis] + t[1][axis] + t[2][axis]) / 3.0 <= cut);
    }
  }
  SECTION("levels out of range are refused") {
    CHECK_THROWS_AS(make_defective_soup(m, MeshDefect::CutOpen, 0.0, 1), InvalidInput);
    CHECK_THROWS_AS(make_defective_soup(m, MeshDefect::CutOpen, 1.0, 1), InvalidInput);
    CHECK_THROWS_AS(make_defective_soup(m, MeshDefect::FlippedFaces, 0.0, 1), InvalidInput);
    CHECK_THROWS_AS(make_defective_soup(m, MeshDefect::FlippedFaces, 1.5, 1), InvalidInput);
    CHECK_NOTHROW(make_defective_soup(m, MeshDefect::FlippedFaces, 1.0, 1));
  }
}

TEST_CASE("robustness foreign meshes: each defect is refused, repaired or flagged, with exact values",
          "[robustness][foreign]") {
  const LabelVolume mask = ball();
  const ImageVolume img = layered_image(mask, kLayers);
  const RobustnessResult r = run_robustness(img, mask,
                                            foreign({{MeshDefect::RawMarchingCubes, {1.0}},
                                                     {MeshDefect::CutOpen, {0.2}},
                                                     {MeshDefect::FlippedFaces, {0.1}},
                                                     {MeshDefect::Inverted, {1.0}},
                                                     {MeshDefect::Stl, {1.0}}}));
  const auto clean = rows_of(r, "clean", 0.0, "exact");
  REQUIRE(clean.at({1, "internal", "mean"}) == 1000.0);
  REQUIRE(clean.at({1, "external", "mean"}) == 0.0);
  const double clean_vertices = clean.at({1, "", "vertices"});
  // 5 defects × 2 inside tests, one seed.
  REQUIRE(r.runs.size() == 10);

  SECTION("raw marching cubes: internal and external exact, every euclidean lookup a tie") {
    for (const char* in : {"exact", "winding"}) {
      const auto d = rows_of(r, "mesh_raw_mc", 1.0, in);
      CHECK(d.at({1, "", "refused"}) == 0.0);
      for (const char* c : {"internal", "external"}) {
        CHECK(d.at({1, c, "dhu_p95"}) == Approx(0.0).margin(1e-9));
        CHECK(d.at({1, c, "bias_mean"}) == 0.0);
      }
      // Ties broken toward the inside voxel: euclidean reads layer −1 everywhere, as internal does.
      CHECK(clean.at({1, "euclidean", "mean"}) + d.at({1, "euclidean", "bias_mean"}) ==
            Approx(1000.0).margin(1e-9));
      CHECK(d.at({1, "", "new_warnings"}) >= 1.0);  // the tie rate is flagged
    }
    const RobustnessRun& run = run_of(r, "mesh_raw_mc", InsideMethod::Exact);
    REQUIRE(run.bones.size() == 1);
    // Every raw vertex lies halfway between two voxel centres: at distance ½ from the clean surface's
    // vertices' edges, so the match distance is at most half a voxel diagonal.
    CHECK(rows_of(r, "mesh_raw_mc", 1.0, "exact").at({1, "", "match_dist_p95_mm"}) < 0.5);
  }
  SECTION("inverted: reoriented by the reader and said, values exactly the clean ones") {
    for (const char* in : {"exact", "winding"}) {
      const auto d = rows_of(r, "mesh_inverted", 1.0, in);
      CHECK(d.at({1, "", "refused"}) == 0.0);
      CHECK(d.at({1, "", "vertices"}) == clean_vertices);
      for (const char* c : {"euclidean", "internal", "external"}) {
        CHECK(d.at({1, c, "dhu_p95"}) == Approx(0.0).margin(1e-9));
        CHECK(d.at({1, c, "missing_fraction"}) == 0.0);
      }
      CHECK(d.at({1, "", "new_warnings"}) >= 1.0);
    }
  }
  SECTION("flipped faces: refused by the exact test's strict reading, repaired exactly under winding") {
    const auto ex = rows_of(r, "mesh_flipped_faces", 0.1, "exact");
    CHECK(ex.at({1, "", "refused"}) == 1.0);
    CHECK(ex.count({1, "internal", "dhu_p95"}) == 0);
    CHECK(
        any_note_contains(run_of(r, "mesh_flipped_faces", InsideMethod::Exact), "inconsistent orientation"));
    const auto w = rows_of(r, "mesh_flipped_faces", 0.1, "winding");
    CHECK(w.at({1, "", "refused"}) == 0.0);
    CHECK(w.at({1, "", "vertices"}) == clean_vertices);
    for (const char* c : {"euclidean", "internal", "external"})
      CHECK(w.at({1, c, "dhu_p95"}) == Approx(0.0).margin(1e-9));
    CHECK(w.at({1, "", "new_warnings"}) >= 1.0);  // "faces reversed" by the repair
  }
  SECTION("cut open: refused by the exact test, mapped and flagged as open under winding") {
    CHECK(rows_of(r, "mesh_cut_open", 0.2, "exact").at({1, "", "refused"}) == 1.0);
    CHECK(any_note_contains(run_of(r, "mesh_cut_open", InsideMethod::Exact), "closed mesh"));
    const auto w = rows_of(r, "mesh_cut_open", 0.2, "winding");
    CHECK(w.at({1, "", "refused"}) == 0.0);
    CHECK(w.at({1, "", "vertices"}) < clean_vertices);
    CHECK(w.at({1, "", "new_warnings"}) >= 1.0);  // "an open surface (N border edges)"
    // Far from the cut the winding number is 1 inside and 0 outside: the values are the clean ones.
    CHECK(w.at({1, "internal", "dhu_median"}) == Approx(0.0).margin(1e-9));
    CHECK(w.at({1, "external", "dhu_median"}) == Approx(0.0).margin(1e-9));
  }
  SECTION("STL: merged back to the same vertices, float32 corners change no value") {
    for (const char* in : {"exact", "winding"}) {
      const auto d = rows_of(r, "mesh_stl", 1.0, in);
      CHECK(d.at({1, "", "refused"}) == 0.0);
      CHECK(d.at({1, "", "vertices"}) == clean_vertices);
      CHECK(d.at({1, "", "match_dist_p95_mm"}) < 1e-5);
      CHECK(d.at({1, "", "new_warnings"}) >= 1.0);  // "STL triangles merged"
      for (const char* c : {"internal", "external"}) CHECK(d.at({1, c, "bias_mean"}) == 0.0);
      for (const char* c : {"internal", "external"})
        CHECK(d.at({1, c, "dhu_p95"}) == Approx(0.0).margin(1e-9));
    }
  }
}

TEST_CASE("robustness foreign meshes: options checked before any work", "[robustness][foreign]") {
  const LabelVolume mask = ball();
  const ImageVolume img = layered_image(mask, kLayers);
  RobustnessOptions o = foreign({{MeshDefect::CutOpen, {1.0}}});
  CHECK_THROWS_AS(validate_robustness_options(o), InvalidOption);
  o = foreign({{MeshDefect::Inverted, {1.0}}});
  o.mesh_transport = nullptr;
  CHECK_THROWS_AS(run_robustness(img, mask, o), InvalidOption);
  o = foreign({{MeshDefect::FlippedFaces, {}}});
  CHECK_THROWS_AS(validate_robustness_options(o), InvalidOption);
  CHECK(parse_defect_sweep("mesh_flipped_faces:0.01,0.1").levels == std::vector<double>{0.01, 0.1});
  CHECK(parse_defect_sweep("mesh_inverted").levels == default_defect_levels(MeshDefect::Inverted));
  CHECK_THROWS_AS(parse_defect_sweep("mesh_torn"), InvalidInput);
  CHECK_THROWS_AS(parse_defect_sweep("mesh_cut_open:0.1,x"), InvalidInput);
}

TEST_CASE("robustness reference regions: agreement of every run's regions with a reference mask",
          "[robustness][reference]") {
  // Oracle: a reference that calls every voxel of L1 "body" (49). Each vertex then has the reference
  // class body, so the agreement is the area of the vertices the method put in the body over the area of
  // all vertices: computable from the kept mesh's v:region and vertex areas.
  SpinePhantomOptions po;
  const SpinePhantom ph = make_spine_phantom(po);
  auto reference = std::make_shared<LabelVolume>(ph.labels.grid, 0);
  const int l1 = 20;
  for (std::size_t i = 0; i < ph.labels.data.size(); ++i)
    if (ph.labels.data[i] == l1) reference->data[i] = 49;
  RobustnessOptions o;
  o.sweeps = {{MaskNoiseModel::SurfaceOffset, {0.5}}};
  o.criteria = {MapCriterion::Internal};
  o.convention = LabelConvention::Verse;
  o.labels = {l1};
  o.reference = reference;
  o.keep_meshes = KeepMeshes::All;
  const RobustnessResult r = run_robustness(ph.ct, ph.labels, o);
  auto expected = [](const Mesh& m) {
    const auto region = m.property_map<VertexIndex, int>(prop::region).first;
    const std::vector<double> area = vertex_areas(m);
    double body = 0, total = 0;
    for (VertexIndex v : m.vertices()) {
      total += area[std::size_t(v)];
      if (region[v] == 0) body += area[std::size_t(v)];
    }
    return body / total;
  };
  REQUIRE(r.clean.bones.size() == 1);
  REQUIRE(r.runs.size() == 1);
  REQUIRE(r.runs[0].bones.size() == 1);
  const double clean_expected = expected(*r.clean.bones[0].mesh);
  const double noisy_expected = expected(*r.runs[0].bones[0].mesh);
  CHECK(clean_expected > 0.2);
  CHECK(clean_expected < 0.9);
  const auto clean = rows_of(r, "clean", 0.0, "exact");
  CHECK(clean.at({l1, "", "reference_agreement"}) == Approx(clean_expected).epsilon(1e-12));
  const auto n = rows_of(r, "surface_offset", 0.5, "exact");
  CHECK(n.at({l1, "", "reference_agreement"}) == Approx(noisy_expected).epsilon(1e-12));
  CHECK(n.at({l1, "", "reference_agreement_delta"}) == Approx(noisy_expected - clean_expected).margin(1e-12));
  // A reference on another grid is refused.
  o.reference = std::make_shared<LabelVolume>(Grid::axis_aligned({3, 3, 3}, Vec3(1, 1, 1)), 0);
  CHECK_THROWS_AS(run_robustness(ph.ct, ph.labels, o), InvalidInput);
}
