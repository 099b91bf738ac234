// The canal method (vertebra_regions.h): the spine phantom's true regions and landmarks, an oblique grid, the
// statuses, the nearest-voxel transfer against brute force, thread-count invariance, and the real C6 with
// expert subregions (tptbox_mri) against the bar.
#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <vector>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;

namespace {

const std::array<std::vector<int>, 3> kPhantomClasses{{{1}, {2}, {3}}};
const std::array<std::vector<int>, 3> kTptboxClasses{{{49, 50}, {41}, {42, 43, 44, 45, 46, 47, 48}}};

struct Phantom1mm {
  SpinePhantom ph;
  LabelVolume truth;
  std::map<int, std::shared_ptr<Mesh>> meshes;
};

//! The phantom on a 1 mm grid (or the given grid), noise-free, with a fractured L2; cached.
const Phantom1mm& phantom(bool oblique = false) {
  static std::map<bool, std::unique_ptr<Phantom1mm>> cache;
  auto& slot = cache[oblique];
  if (slot) return *slot;
  slot = std::make_unique<Phantom1mm>();
  SpinePhantomOptions po;
  po.spacing_mm = Vec3(1, 1, 1);
  po.noise_hu = 0.0;
  po.supersampling = 1;
  po.fractured = {"L2"};
  if (oblique) {
    const Mat3 rot = Eigen::AngleAxisd(0.35, Vec3(0.2, -0.6, 0.77).normalized()).toRotationMatrix();
    po.grid = spine_phantom_grid(rot * Vec3(1.0, 1.1, 0.9).asDiagonal());
  }
  slot->ph = make_spine_phantom(po);
  slot->truth = LabelVolume(slot->ph.labels.grid);
  for (std::size_t i = 0; i < slot->truth.data.size(); ++i) slot->truth.data[i] = slot->ph.regions.data[i];
  for (auto& s : extract_surfaces(slot->ph.labels).surfaces) slot->meshes[s.label] = s.mesh;
  return *slot;
}

//! A mask on a 1 mm grid: label 1 where inside(x) holds.
template <class F>
LabelVolume shape(const F& inside, const Index3& dims = {70, 70, 40},
                  const Vec3& origin = Vec3(-35, -35, -20)) {
  LabelVolume v(Grid::axis_aligned(dims, Vec3(1, 1, 1), origin));
  for (std::int64_t k = 0; k < v.grid.nz(); ++k)
    for (std::int64_t j = 0; j < v.grid.ny(); ++j)
      for (std::int64_t i = 0; i < v.grid.nx(); ++i)
        if (inside(v.grid.to_world(i, j, k))) v.at(i, j, k) = 1;
  return v;
}

Mesh surface(const LabelVolume& lab, int label) {
  ExtractSurfacesOptions eo;
  eo.labels = {label};
  return *extract_surfaces(lab, eo).surfaces.at(0).mesh;
}

//! The 1 mm phantom's L3 classified at its true centroid (the clean reference of the perturbation tests).
VertebraRegionVoxels clean_l3(const Phantom1mm& p) {
  const auto& vt = p.ph.vertebrae.at(2);
  VertebraRegionVoxels clean = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm);
  REQUIRE(clean.status == VertebraRegionsStatus::Ok);
  return clean;
}

}  // namespace

TEST_CASE("canal regions: the spine phantom's true regions and landmarks", "[spine][canal]") {
  const Phantom1mm& p = phantom();
  for (const auto& vt : p.ph.vertebrae) {
    for (bool estimated : {false, true}) {
      Mesh mesh = *p.meshes.at(vt.label);
      const Vec3 c =
          estimated ? estimate_body_centroid(p.ph.labels, vt.label).centroid_mm : vt.body_centroid_mm;
      const VertebraRegionsResult r = vertebra_regions(mesh, p.ph.labels, vt.label, c);
      const RegionAgreement a =
          region_agreement(mesh, vertex_regions_of(mesh), p.ph.labels, vt.label, p.truth, kPhantomClasses);
      const auto& L = r.landmarks;
      INFO(vt.name << (estimated ? " estimated" : " true") << " centroid: " << to_string(r.status)
                   << ", agreement " << a.agreement << ", R_b " << L.body_radius_mm << ", t "
                   << L.ring_thickness_mm << ", front " << L.canal_front_mm << ", canal centre "
                   << L.canal_centre_mm.transpose() << ", w " << L.arch_w_lo_mm << ".." << L.arch_w_hi_mm);
      REQUIRE(r.status == VertebraRegionsStatus::Ok);
      // The bar (>= 90 %) is for the healthy vertebrae; the wedge-fractured L2 is reported
      // (measured 91.2–91.4 %).
      CHECK(a.agreement >= (vt.fractured ? 0.85 : 0.90));
      CHECK(r.unassigned_vertices == 0);
      // Frame: the phantom's posterior is −y, its axis +z; e_ap points at the centre of mass, which the
      // spinous process (tilted 20° inferior) lowers: 7° of tilt, 13° with the wedge fracture.
      CHECK(L.axes.row(1).dot(Vec3(0, -1, 0).transpose()) > (vt.fractured ? 0.97 : 0.99));
      CHECK(L.axes.row(2).dot(Vec3(0, 0, 1).transpose()) > (vt.fractured ? 0.97 : 0.99));
      // The canal: 16 mm wide, between the body's posterior wall (14 mm behind the vertebra's origin) and the
      // lamina (18 mm further back).
      const Vec3 rel = L.canal_centre_mm - vt.origin_mm;
      CHECK(std::abs(rel.x()) < 1.5);
      CHECK(rel.y() < -14.0);
      CHECK(rel.y() > -32.0);
      // Its front is the posterior wall: 14 mm behind the origin, seen from the centroid, plus half a cell.
      // Measured 1.1–1.7 mm behind it whatever the centroid (true 1.49, the core's 1.14, the body region's
      // 1.66 mm): the 5th percentile of the canal's cells in the projection along the tilted e_si.
      const double wall = (vt.origin_mm.y() - 14.0 - c.y()) * -1.0;
      if (!vt.fractured) CHECK(L.canal_front_mm == Approx(wall + 0.5).margin(2.0));
      // The ring: laminae 3.5 mm thick, pedicles 6 mm wide.
      CHECK(L.ring_thickness_mm > 3.0);
      CHECK(L.ring_thickness_mm < 7.0);
      CHECK(r.region_area_mm2[0] + r.region_area_mm2[1] + r.region_area_mm2[2] ==
            Approx(surface_stats(mesh).area_mm2));
    }
  }
}

TEST_CASE("canal regions: an oblique, anisotropic grid", "[spine][canal]") {
  const Phantom1mm& p = phantom(true);
  for (const auto& vt : p.ph.vertebrae) {
    Mesh mesh = *p.meshes.at(vt.label);
    const VertebraRegionsResult r = vertebra_regions(
        mesh, p.ph.labels, vt.label, estimate_body_centroid(p.ph.labels, vt.label).centroid_mm);
    const RegionAgreement a =
        region_agreement(mesh, vertex_regions_of(mesh), p.ph.labels, vt.label, p.truth, kPhantomClasses);
    INFO(vt.name << ": " << to_string(r.status) << ", agreement " << a.agreement);
    REQUIRE(r.status == VertebraRegionsStatus::Ok);
    CHECK(a.agreement >= (vt.fractured ? 0.85 : 0.90));  // fractured L2: measured 91.3 %
    CHECK(r.landmarks.axes.row(2).dot(Vec3(0, 0, 1).transpose()) > (vt.fractured ? 0.97 : 0.99));
  }
}

TEST_CASE("canal regions: the same regions for any thread count", "[spine][canal]") {
  const Phantom1mm& p = phantom();
  const auto& vt = p.ph.vertebrae[2];
  VertebraRegionsOptions serial;
  serial.parallel = false;
  const VertebraRegionVoxels a = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, serial);
  const VertebraRegionVoxels b = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm);
  CHECK(a.region == b.region);
  CHECK(a.landmarks.ring_thickness_mm == b.landmarks.ring_thickness_mm);
  CHECK(a.landmarks.canal_front_mm == b.landmarks.canal_front_mm);
}

TEST_CASE("canal regions: a prepared vertebra gives the regions of the unprepared runs", "[spine][canal]") {
  // Oracle: vertebra_region_voxels without a prepared vertebra (everything recomputed). The spine's runs on
  // one vertebra (moved centroids, other ball radii, the trabecular ROI) share one prepare_vertebra.
  const Phantom1mm& p = phantom(true);
  const auto& vt = p.ph.vertebrae[1];
  VertebraRegionsOptions shared;
  shared.prepared = prepare_vertebra(p.ph.labels, vt.label);
  for (const double fraction : {0.5, 0.45, 0.55, 0.5}) {  // 0.5 twice: the second from the cache
    for (const Vec3& move : {Vec3(0, 0, 0), Vec3(1.5, 0, 0), Vec3(0, -1.5, 0), Vec3(0, 0, 1.5)}) {
      VertebraRegionsOptions fresh;
      fresh.body_ball_fraction = shared.body_ball_fraction = fraction;
      const Vec3 c = vt.body_centroid_mm + move;
      const VertebraRegionVoxels a = vertebra_region_voxels(p.ph.labels, vt.label, c, fresh);
      const VertebraRegionVoxels b = vertebra_region_voxels(p.ph.labels, vt.label, c, shared);
      // The same run again: recalled from the prepared vertebra (the spine asks for it three times).
      const VertebraRegionVoxels b2 = vertebra_region_voxels(p.ph.labels, vt.label, c, shared);
      INFO("ball fraction " << fraction << ", centroid moved " << move.transpose());
      CHECK(a.status == b.status);
      CHECK(a.region == b.region);
      CHECK(a.thick_body == b.thick_body);
      CHECK(b2.status == a.status);
      CHECK(b2.region == a.region);
      CHECK(b2.thick_body == a.thick_body);
      CHECK(b2.landmarks.canal_front_mm == a.landmarks.canal_front_mm);
      CHECK(a.landmarks.ball_radius_mm == b.landmarks.ball_radius_mm);
      CHECK(a.landmarks.ring_thickness_mm == b.landmarks.ring_thickness_mm);
      CHECK(a.landmarks.canal_front_mm == b.landmarks.canal_front_mm);
    }
  }
  // Another option right after a run (same centroid): not the recalled run.
  {
    VertebraRegionsOptions other = shared;
    other.body_ball_fraction = 0.5;
    const VertebraRegionVoxels x = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, other);
    other.rim_fraction = 1.0;
    VertebraRegionsOptions fresh;
    fresh.rim_fraction = 1.0;
    const VertebraRegionVoxels y = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, other);
    const VertebraRegionVoxels z = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, fresh);
    CHECK(y.thick_body == z.thick_body);
    CHECK(y.region == z.region);
    CHECK(x.thick_body != y.thick_body);
  }
  // The crop taken from the label's box (label_boxes, as analyse_spine does) is the crop of the scan.
  {
    const auto boxes = osteomap::label_boxes(p.ph.labels);
    VertebraRegionsOptions boxed;
    boxed.prepared = prepare_vertebra(p.ph.labels, vt.label, {}, &boxes.at(vt.label));
    const VertebraRegionVoxels a = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, shared);
    const VertebraRegionVoxels b = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, boxed);
    CHECK(a.offset == b.offset);
    CHECK(a.grid.dims() == b.grid.dims());
    CHECK(a.label_voxel == b.label_voxel);
    CHECK(a.region == b.region);
  }
  // A prepared vertebra of another label or mask is refused, not used.
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, p.ph.vertebrae[2].label, vt.body_centroid_mm, shared),
                  InvalidInput);
  const LabelVolume copy = p.ph.labels;
  CHECK_THROWS_AS(vertebra_region_voxels(copy, vt.label, vt.body_centroid_mm, shared), InvalidInput);
  CHECK_THROWS_AS(prepare_vertebra(p.ph.labels, 99), InvalidInput);
}

TEST_CASE("canal regions: each vertex takes the region of the nearest voxel of the label", "[spine][canal]") {
  const Phantom1mm& p = phantom(true);  // oblique, anisotropic: the index box must be the world ball's
  const auto& vt = p.ph.vertebrae[0];
  const Mesh& mesh = *p.meshes.at(vt.label);
  const VertebraRegionVoxels vox = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm);
  REQUIRE(vox.status == VertebraRegionsStatus::Ok);
  const std::vector<int> reg = regions_at_vertices(mesh, vox);
  std::vector<std::pair<Vec3, std::int64_t>> voxels;
  for (std::int64_t k = 0; k < vox.grid.nz(); ++k)
    for (std::int64_t j = 0; j < vox.grid.ny(); ++j)
      for (std::int64_t i = 0; i < vox.grid.nx(); ++i) {
        const std::int64_t lin = vox.grid.linear_index(i, j, k);
        if (vox.label_voxel[std::size_t(lin)]) voxels.emplace_back(vox.grid.to_world(i, j, k), lin);
      }
  int checked = 0;
  for (VertexIndex v : mesh.vertices()) {
    if (std::size_t(v) % 37 != 0) continue;
    const Point3& q = mesh.point(v);
    const Vec3 x(q.x(), q.y(), q.z());
    double best = std::numeric_limits<double>::infinity();
    std::int64_t best_lin = -1;
    for (const auto& [w, lin] : voxels) {
      const double d = (w - x).squaredNorm();
      if (d < best || (d == best && lin < best_lin)) best = d, best_lin = lin;
    }
    REQUIRE(reg[std::size_t(v)] == vox.region[std::size_t(best_lin)]);
    ++checked;
  }
  CHECK(checked > 100);
}

TEST_CASE("canal regions: a fragment that touches neither body nor arch stays a process", "[spine][canal]") {
  // Regression: step 5 made every non-body piece without an arch voxel body, so a process cut off by noise
  // (TotalSegmentator's transverse processes at 3 mm under boundary noise) became body. A ball of the
  // label 6 mm behind the most posterior voxel of L3 (the spinous process's tip) touches nothing.
  const Phantom1mm& p = phantom();
  const auto& vt = p.ph.vertebrae.at(2);
  LabelVolume lab = p.ph.labels;
  const Grid& g = lab.grid;
  Vec3 tip = Vec3::Zero();
  double best = std::numeric_limits<double>::infinity();
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        if (lab.at(i, j, k) == vt.label && g.to_world(i, j, k).y() < best) {
          best = g.to_world(i, j, k).y();
          tip = g.to_world(i, j, k);
        }
  const Vec3 centre = tip - Vec3(0, 6.5, 0);  // the phantom's posterior is −y
  std::int64_t added = 0;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        if ((g.to_world(i, j, k) - centre).norm() <= 2.6) {
          REQUIRE(lab.at(i, j, k) == 0);
          lab.at(i, j, k) = vt.label;
          ++added;
        }
  REQUIRE(added > 50);
  const VertebraRegionVoxels vox = vertebra_region_voxels(lab, vt.label, vt.body_centroid_mm);
  REQUIRE(vox.status == VertebraRegionsStatus::Ok);
  const Vec3 ijk = vox.grid.to_index(centre);
  const Index3 c{std::llround(ijk.x()), std::llround(ijk.y()), std::llround(ijk.z())};
  REQUIRE(vox.grid.contains(c[0], c[1], c[2]));
  CHECK(int(vox.region[std::size_t(vox.grid.linear_index(c[0], c[1], c[2]))]) == 2);
  // Every cell of the fragment is a process.
  for (std::int64_t k = 0; k < vox.grid.nz(); ++k)
    for (std::int64_t j = 0; j < vox.grid.ny(); ++j)
      for (std::int64_t i = 0; i < vox.grid.nx(); ++i)
        if ((vox.grid.to_world(i, j, k) - centre).norm() <= 2.0)
          REQUIRE(int(vox.region[std::size_t(vox.grid.linear_index(i, j, k))]) == 2);
}

TEST_CASE("canal regions: a ring opened by a gap is still the canal, not a hole of the processes",
          "[spine][canal]") {
  // Regression: the canal search stopped at the first closing level with a candidate. With the ring open
  // (boundary noise cut the phantom L1's lamina at 1.5 mm), a small hole behind it, found without closing,
  // became the canal: front 42.4 instead of 16.9 mm, agreement with the clean run 75 %. Here: L3's ring cut
  // open on one side by a 2 mm slot (closed at 2 cells), and a hole of radius 1.6 mm drilled along e_si
  // through the bone on the midline behind the canal.
  const Phantom1mm& p = phantom();
  const auto& vt = p.ph.vertebrae.at(2);
  const VertebraRegionVoxels clean = clean_l3(p);
  REQUIRE(clean.landmarks.closing_voxels == 0);
  const VertebraLandmarks& L = clean.landmarks;
  const Vec3 cc = L.axes * (L.canal_centre_mm - L.centroid_mm);  // the canal's centre, frame mm
  LabelVolume lab = p.ph.labels;
  const Grid& g = lab.grid;
  // The posterior-most label voxel on the midline: the hole sits halfway between it and the canal's centre.
  double v_tip = -std::numeric_limits<double>::infinity();
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        if (lab.at(i, j, k) == vt.label) {
          const Vec3 f = L.axes * (g.to_world(i, j, k) - L.centroid_mm);
          if (std::abs(f.x() - cc.x()) <= 1.0) v_tip = std::max(v_tip, f.y());
        }
  const Eigen::Vector2d hole(cc.x(), 0.5 * (cc.y() + v_tip));
  std::int64_t slot = 0, drilled = 0;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i) {
        if (lab.at(i, j, k) != vt.label) continue;
        const Vec3 f = L.axes * (g.to_world(i, j, k) - L.centroid_mm);
        if (f.x() < cc.x() && std::abs(f.y() - cc.y()) < 1.0) {
          lab.at(i, j, k) = 0;
          ++slot;
        } else if ((Eigen::Vector2d(f.x(), f.y()) - hole).norm() <= 1.6) {
          lab.at(i, j, k) = 0;
          ++drilled;
        }
      }
  REQUIRE(slot > 20);
  REQUIRE(drilled > 20);
  const VertebraRegionVoxels cut = vertebra_region_voxels(lab, vt.label, vt.body_centroid_mm);
  REQUIRE(cut.status == VertebraRegionsStatus::Ok);
  CHECK(cut.landmarks.closing_voxels > 0);
  CHECK(std::abs(cut.landmarks.canal_front_mm - L.canal_front_mm) < 1.0);
  CHECK(cut.landmarks.canal_area_mm2 > 0.8 * L.canal_area_mm2);
  // Without closing, the drilled hole is the only candidate: the old rule's canal. It is too small to be a
  // canal (equivalent radius < 0.25 R_b), so the method says no_canal rather than regions around it.
  VertebraRegionsOptions no_closing;
  no_closing.max_closing_voxels = 0;
  CHECK(vertebra_region_voxels(lab, vt.label, vt.body_centroid_mm, no_closing).status ==
        VertebraRegionsStatus::NoCanal);
  no_closing.min_canal_radius_fraction = 0.0;
  const VertebraRegionVoxels first = vertebra_region_voxels(lab, vt.label, vt.body_centroid_mm, no_closing);
  REQUIRE(first.status == VertebraRegionsStatus::Ok);
  CAPTURE(first.landmarks.canal_area_mm2, L.canal_area_mm2, L.body_radius_mm);
  CHECK(first.landmarks.canal_area_mm2 < 0.2 * L.canal_area_mm2);
  CHECK(first.landmarks.canal_front_mm > L.canal_front_mm + 5.0);
  CHECK(std::sqrt(first.landmarks.canal_area_mm2 / M_PI) < 0.25 * L.body_radius_mm);
  CHECK(std::sqrt(L.canal_area_mm2 / M_PI) > 0.4 * L.body_radius_mm);
}

TEST_CASE("canal regions: statuses no_axis and no_canal leave no regions", "[spine][canal]") {
  SECTION("a ball around its own centroid: no anterior-posterior axis") {
    const LabelVolume lab = shape([](const Vec3& x) { return x.norm() <= 12.0; });
    Mesh mesh = surface(lab, 1);
    const VertebraRegionsResult r = vertebra_regions(mesh, lab, 1, Vec3::Zero());
    CHECK(r.status == VertebraRegionsStatus::NoAxis);
    for (int k : vertex_regions_of(mesh)) REQUIRE(k == -1);
  }
  SECTION("a body with a solid posterior block: no canal") {
    const LabelVolume lab = shape([](const Vec3& x) {
      const bool body = x.x() * x.x() / 400.0 + x.y() * x.y() / 225.0 <= 1.0 && std::abs(x.z()) <= 11.0;
      const bool block =
          std::abs(x.x()) <= 10.0 && x.y() <= -10.0 && x.y() >= -30.0 && std::abs(x.z()) <= 5.0;
      return body || block;
    });
    Mesh mesh = surface(lab, 1);
    const VertebraRegionsResult r = vertebra_regions(mesh, lab, 1, Vec3(0, 2, 0));
    CHECK(r.status == VertebraRegionsStatus::NoCanal);
    for (int k : vertex_regions_of(mesh)) REQUIRE(k == -1);
    CHECK(std::string(to_string(r.status)) == "no_canal");
    CHECK(parse_vertebra_regions_status("no_ring") == VertebraRegionsStatus::NoRing);
    CHECK_THROWS_AS(parse_vertebra_regions_status("nope"), InvalidInput);
    // The thick body is still there (a trabecular ROI can use it).
    const VertebraRegionVoxels vox = vertebra_region_voxels(lab, 1, Vec3(0, 2, 0));
    std::int64_t thick = 0;
    for (auto t : vox.thick_body) thick += t;
    CHECK(thick > 5000);
  }
}

TEST_CASE("canal regions: bad input throws", "[spine][canal]") {
  const Phantom1mm& p = phantom();
  const auto& vt = p.ph.vertebrae[0];
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, 99, vt.body_centroid_mm), InvalidInput);
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, Vec3(NAN, 0, 0)), InvalidInput);
  VertebraRegionsOptions o;
  o.body_ball_fraction = 1.0;
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  o = {};
  o.max_closing_voxels = 9;
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  o = {};
  o.min_canal_radius_fraction = std::nan("");
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  o.min_canal_radius_fraction = 1.5;
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  o = {};
  o.projection_min_run_voxels = -0.5;
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  o.projection_min_run_voxels = 3.5;
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  o = {};
  o.analysis_spacing_mm = -0.5;
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  CHECK_THROWS_AS(prepare_vertebra(p.ph.labels, vt.label, o), InvalidInput);
  o = {};
  o.analysis_smoothing_vox = 3.5;
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  // A prepared vertebra made on another analysis grid is refused, not silently used.
  o = {};
  o.prepared = prepare_vertebra(p.ph.labels, vt.label);
  o.analysis_spacing_mm = 0.0;
  CHECK_THROWS_AS(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o), InvalidInput);
  Mesh empty;
  CHECK_THROWS_AS(vertebra_regions(empty, p.ph.labels, vt.label, vt.body_centroid_mm), InvalidInput);
  const Mesh& m = *p.meshes.at(vt.label);
  const std::vector<int> a(m.num_vertices(), 1);
  CHECK(region_agreement(m, a, a) == Approx(1.0));
  CHECK_THROWS_AS(region_agreement(m, a, std::vector<int>(3, 0)), InvalidInput);
}

TEST_CASE("canal regions: tptbox_mri C6 against its expert subregions (>= 85 %)",
          "[spine][canal][realdata]") {
  const std::string vp = test::shared_file("tptbox_mri/sub-mri_seg-vert_label-6_msk.nii.gz");
  const std::string sp = test::shared_file("tptbox_mri/sub-mri_seg-subreg_label-6_msk.nii.gz");
  if (vp.empty() || sp.empty()) return;
  const LabelVolume vert = io::read_labels(vp), sub = io::read_labels(sp);
  Mesh mesh = surface(vert, 6);
  const VertebraRegionsResult r =
      vertebra_regions(mesh, vert, 6, estimate_body_centroid(vert, 6).centroid_mm);
  const RegionAgreement a = region_agreement(mesh, vertex_regions_of(mesh), vert, 6, sub, kTptboxClasses);
  INFO("C6: " << to_string(r.status) << ", agreement " << a.agreement << ", t "
              << r.landmarks.ring_thickness_mm);
  if (test::report_enabled()) WARN("canal method on C6: agreement " << a.agreement);
  REQUIRE(r.status == VertebraRegionsStatus::Ok);
  CHECK(a.agreement >= 0.85);
  CHECK(a.unmatched_area_mm2 == 0.0);
}

TEST_CASE("canal regions: one-voxel bumps into the canal, in different slices, do not shrink its footprint",
          "[spine][canal]") {
  // Regression: the projection along e_si counted a cell of the (u, v) plane as bone when any cell of its
  // column was, so one-voxel bumps of a noisy boundary into the canal, each in its own slice and sector,
  // added up to a footprint shrunk all round (TotalSegmentator's 3 mm L1 lost a third of its canal's area
  // at boundary noise p = 0.5). Now a column is bone when it holds a run of bone longer than one voxel of
  // the mask. Oracle: the clean phantom L3's canal. Bumps: in every slice of the arch's height, the canal's
  // background voxels that touch the wall in that slice, in one 45° sector around the canal's centre that
  // turns from slice to slice.
  const Phantom1mm& p = phantom();
  const auto& vt = p.ph.vertebrae.at(2);
  const VertebraRegionVoxels clean = clean_l3(p);
  const VertebraLandmarks& L = clean.landmarks;
  const Vec3 cc = L.axes * (L.canal_centre_mm - L.centroid_mm);
  const double canal_radius = std::sqrt(L.canal_area_mm2 / M_PI);
  LabelVolume lab = p.ph.labels;
  const Grid& g = lab.grid;
  std::int64_t bumps = 0;
  for (std::int64_t k = 1; k + 1 < g.nz(); ++k)
    for (std::int64_t j = 1; j + 1 < g.ny(); ++j)
      for (std::int64_t i = 1; i + 1 < g.nx(); ++i) {
        if (p.ph.labels.at(i, j, k) != 0) continue;
        const Vec3 f = L.axes * (g.to_world(i, j, k) - L.centroid_mm);
        const double du = f.x() - cc.x(), dv = f.y() - cc.y();
        if (std::hypot(du, dv) > canal_radius + 2.0 || f.z() < L.arch_w_lo_mm || f.z() > L.arch_w_hi_mm)
          continue;
        const bool touches =
            p.ph.labels.at(i - 1, j, k) == vt.label || p.ph.labels.at(i + 1, j, k) == vt.label ||
            p.ph.labels.at(i, j - 1, k) == vt.label || p.ph.labels.at(i, j + 1, k) == vt.label;
        const int sector = int(std::floor((std::atan2(dv, du) + M_PI) / (M_PI / 4.0))) % 8;
        if (touches && sector == int(k % 8)) {
          lab.at(i, j, k) = vt.label;
          ++bumps;
        }
      }
  REQUIRE(bumps > 50);
  const VertebraRegionVoxels bumped = vertebra_region_voxels(lab, vt.label, vt.body_centroid_mm);
  VertebraRegionsOptions any_cell;
  any_cell.projection_min_run_voxels = 0.0;
  const VertebraRegionVoxels before = vertebra_region_voxels(lab, vt.label, vt.body_centroid_mm, any_cell);
  REQUIRE(bumped.status == VertebraRegionsStatus::Ok);
  REQUIRE(before.status == VertebraRegionsStatus::Ok);
  INFO("canal area: clean " << L.canal_area_mm2 << ", bumped " << bumped.landmarks.canal_area_mm2
                            << ", bumped with any cell of a column " << before.landmarks.canal_area_mm2
                            << " mm^2; front " << L.canal_front_mm << " / " << bumped.landmarks.canal_front_mm
                            << " / " << before.landmarks.canal_front_mm << " mm; " << bumps << " bumps");
  // Measured: clean 271 mm², bumped 255 mm² (on the 1 mm mask a bump smoothed onto the 0.75 mm grid can
  // still span the 2 cells the rule asks for), 247 mm² with any cell of a column; the front 16.69, 16.68
  // and 17.43 mm.
  CHECK(bumped.landmarks.projection_run_cells == 2);  // longer than one 1 mm voxel: 2 cells of 0.75 mm
  CHECK(std::abs(bumped.landmarks.canal_front_mm - L.canal_front_mm) < 0.25);
  CHECK(std::abs(before.landmarks.canal_front_mm - L.canal_front_mm) >
        std::abs(bumped.landmarks.canal_front_mm - L.canal_front_mm) + 0.25);
  CHECK(bumped.landmarks.canal_area_mm2 > 1.02 * before.landmarks.canal_area_mm2);
  CHECK(bumped.landmarks.canal_area_mm2 > 0.9 * L.canal_area_mm2);
  CHECK(before.landmarks.projection_run_cells == 1);
}

TEST_CASE("canal regions: a prepared vertebra does not hand back a run made with other canal options",
          "[spine][canal]") {
  // Regression: the prepared vertebra's memory of its last run compared the centroid and some options, not
  // min_canal_radius_fraction (nor projection_min_run_voxels): a second run that differed only there got
  // the first run's result. Oracle: the same runs without a prepared vertebra.
  const Phantom1mm& p = phantom();
  const auto& vt = p.ph.vertebrae.at(2);
  VertebraRegionsOptions o;
  o.prepared = prepare_vertebra(p.ph.labels, vt.label, o);
  const VertebraRegionVoxels a = vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o);
  REQUIRE(a.status == VertebraRegionsStatus::Ok);
  o.min_canal_radius_fraction = 1.0;  // no canal is that large
  CHECK(vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o).status ==
        VertebraRegionsStatus::NoCanal);
  VertebraRegionsOptions plain;
  plain.projection_min_run_voxels = 0.0;
  o = plain;
  o.prepared = prepare_vertebra(p.ph.labels, vt.label, o);
  vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o);
  o.projection_min_run_voxels = 1.0;
  CHECK(
      vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o).landmarks.projection_run_cells ==
      vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm).landmarks.projection_run_cells);
  CHECK(
      vertebra_region_voxels(p.ph.labels, vt.label, vt.body_centroid_mm, o).landmarks.projection_run_cells ==
      2);
}
