// Follow-up geometry on a real pair from ../shared/data: two surfaces of the same lunate in the same frame
// (ManskeLab sample meshes, InjurySample1_R_Lunate_Mesh{,2}.vtk; volumes 1722 vs 2033 mm³: Mesh2 is Mesh
// dilated by ≈ 0.33 mm). Oracles from the data's README and the issue: the symmetric vertex-to-vertex
// Hausdorff distance is 0.89 mm (within 2%); registering one onto the other does not increase their mean
// surface distance (beyond 1 µm, see below); and since both are in one frame the registration is the identity
// within the bar (0.1 mm, 0.2°). Skipped, with a warning, when the data are absent.
// OSTEOMAP_REALDATA_REPORT=1 prints the measured figures.
#include <chrono>
#include <cstdio>
#include <string>

#include "osteomap/algorithms/register_rigid.h"
#include "osteomap/algorithms/surface_distance.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::report_enabled;
using osteomap::test::shared_file;

namespace {

// Mean of the two one-sided mean |d| (point to surface).
double mean_surface_distance(const Mesh& a, const Mesh& b) {
  Mesh ca = a, cb = b;
  const double ab = surface_distance(ca, b).mean_abs_mm;
  const double ba = surface_distance(cb, a).mean_abs_mm;
  return 0.5 * (ab + ba);
}

}  // namespace

TEST_CASE("followup on a real lunate pair: Hausdorff distance and registration",
          "[realdata][registration][distance]") {
  const std::string f1 = shared_file("manskelab_carpal_meshes/InjurySample1_R_Lunate_Mesh.vtk");
  const std::string f2 = shared_file("manskelab_carpal_meshes/InjurySample1_R_Lunate_Mesh2.vtk");
  if (f1.empty() || f2.empty()) return;
  Mesh m1, m2;
  io::read_mesh(f1, m1);
  io::read_mesh(f2, m2);

  const auto v2v = hausdorff_distance(m1, m2, {HausdorffMethod::VertexToVertex});
  CHECK(v2v.symmetric_mm == Approx(0.89).epsilon(0.02));
  const auto v2s = hausdorff_distance(m1, m2, {HausdorffMethod::VertexToSurface});
  CHECK(v2s.symmetric_mm <= v2v.symmetric_mm);
  const auto t0 = std::chrono::steady_clock::now();
  const auto be = hausdorff_distance(m1, m2, {HausdorffMethod::BoundedError, 0.01});
  const double be_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  CHECK(be.symmetric_mm >= v2s.symmetric_mm - 0.01);

  const double before = mean_surface_distance(m1, m2);
  for (int dir = 0; dir < 2; ++dir) {
    const Mesh& moving = dir == 0 ? m1 : m2;
    const Mesh& fixed = dir == 0 ? m2 : m1;
    const auto t1 = std::chrono::steady_clock::now();
    const auto reg = register_rigid(moving, fixed);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count();
    INFO(reg.status);
    CHECK(reg.ok());
    Mesh moved = moving;
    transform_mesh(moved, reg.transform);
    const double after = mean_surface_distance(moved, fixed);
    // The offset-invariant fit registers shape, not distance: it may leave the mean distance a fraction of a
    // micrometre above the identity's (measured +0.1 µm), where a distance-minimising fit would rotate by
    // several degrees to shave it (trimmed, not offset-invariant: −2 µm for a 4.5° turn, Hausdorff 0.89 → 1.7
    // mm).
    CHECK(after <= before + 1e-3);
    const Displacement from_identity = displacement(reg.transform, RigidTransform::identity(), moving);
    CHECK(rotation_angle_deg(reg.transform.rotation) < 0.2);
    CHECK(from_identity.max_mm < 0.1);
    const auto h_after = hausdorff_distance(moved, fixed, {HausdorffMethod::VertexToVertex});
    if (report_enabled())
      std::printf(
          "lunate %s: %s%s, candidate %s, %d iterations, %.0f ms; rotation %.4f deg, max displacement %.4f "
          "mm; "
          "offset %.3f mm, rmse %.3f mm, inliers %.3f; mean surface distance %.6f -> %.6f mm; v2v Hausdorff "
          "%.4f -> "
          "%.4f mm\n",
          dir == 0 ? "Mesh->Mesh2" : "Mesh2->Mesh", describe_outcome(reg.status, reg.reason).c_str(),
          reg.settled ? " (settled)" : "", reg.candidates[std::size_t(reg.candidate)].name.c_str(),
          reg.iterations, ms, rotation_angle_deg(reg.transform.rotation), from_identity.max_mm, reg.offset_mm,
          reg.rmse_mm, reg.inlier_fraction, before, after, v2v.symmetric_mm, h_after.symmetric_mm);
  }
  if (report_enabled())
    std::printf(
        "lunate pair: %zu / %zu vertices; Hausdorff v2v %.4f (%.4f / %.4f), v2s %.4f, bounded %.4f mm (%.0f "
        "ms)\n",
        std::size_t(m1.number_of_vertices()), std::size_t(m2.number_of_vertices()), v2v.symmetric_mm,
        v2v.a_to_b.distance_mm, v2v.b_to_a.distance_mm, v2s.symmetric_mm, be.symmetric_mm, be_ms);
}
