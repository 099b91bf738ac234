// The canal method on a surface (vertebra_regions.h, step 6): every vertex takes the region of the nearest
// voxel centre of the label.
#include "osteomap/algorithms/vertebra_regions.h"

#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "osteomap/algorithms/functional_regions.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"

namespace osteomap {

std::vector<int> regions_at_vertices(const Mesh& mesh, const VertebraRegionVoxels& vox) {
  const Grid& g = vox.grid;
  std::vector<int> out(mesh.num_vertices(), -1);
  const int reach = vox.vertex_reach_cells;  // a surface of the label lies within a voxel of its centres
  std::array<double, 3> inv_rows{};
  for (int a = 0; a < 3; ++a) inv_rows[std::size_t(a)] = g.world_to_index().block<1, 3>(a, 0).norm();
  for (VertexIndex v : mesh.vertices()) {
    const Point3& p = mesh.point(v);
    const Vec3 x(p.x(), p.y(), p.z());
    if (!x.allFinite())
      throw InvalidInput("canal regions: vertex " + std::to_string(std::size_t(v)) + " is not finite");
    const Vec3 q = g.to_index(x);
    const std::int64_t i0 = std::int64_t(std::floor(q[0])), j0 = std::int64_t(std::floor(q[1])),
                       k0 = std::int64_t(std::floor(q[2]));
    double best = std::numeric_limits<double>::infinity();
    std::int64_t best_p = -1;
    for (int ring = 1; ring <= reach && best_p < 0; ++ring)
      for (std::int64_t k = k0 - ring + 1; k <= k0 + ring; ++k)
        for (std::int64_t j = j0 - ring + 1; j <= j0 + ring; ++j)
          for (std::int64_t i = i0 - ring + 1; i <= i0 + ring; ++i) {
            if (!g.contains(i, j, k)) continue;
            const std::int64_t lin = g.linear_index(i, j, k);
            if (!vox.label_voxel[std::size_t(lin)]) continue;
            const double d = (g.to_world(i, j, k) - x).squaredNorm();
            if (d < best || (d == best && lin < best_p)) best = d, best_p = lin;
          }
    // Every voxel centre nearer than the candidate lies in the index box of the world ball of that radius:
    // |Δi_a| ≤ ρ · ‖row a of A⁻¹‖ for any affine A.
    if (best_p >= 0) {
      const double rho = std::sqrt(best);
      std::array<std::int64_t, 3> lo{}, hi{};
      for (int a = 0; a < 3; ++a) {
        const double ext = rho * inv_rows[std::size_t(a)] + 1e-9;
        lo[std::size_t(a)] = std::int64_t(std::floor(q[a] - ext));
        hi[std::size_t(a)] = std::int64_t(std::ceil(q[a] + ext));
      }
      for (std::int64_t k = lo[2]; k <= hi[2]; ++k)
        for (std::int64_t j = lo[1]; j <= hi[1]; ++j)
          for (std::int64_t i = lo[0]; i <= hi[0]; ++i) {
            if (!g.contains(i, j, k)) continue;
            const std::int64_t lin = g.linear_index(i, j, k);
            if (!vox.label_voxel[std::size_t(lin)]) continue;
            const double d = (g.to_world(i, j, k) - x).squaredNorm();
            if (d < best || (d == best && lin < best_p)) best = d, best_p = lin;
          }
      out[std::size_t(v)] = vox.region[std::size_t(best_p)];
    }
  }
  return out;
}

VertebraRegionsResult vertebra_regions(Mesh& mesh, const LabelVolume& labels, int label,
                                       const Vec3& centroid_mm, const VertebraRegionsOptions& options) {
  if (mesh.number_of_vertices() == 0)
    throw InvalidInput("canal regions: label " + std::to_string(label) + ": the mesh has no vertices");
  const VertebraRegionVoxels vox = vertebra_region_voxels(labels, label, centroid_mm, options);
  VertebraRegionsResult r;
  r.status = vox.status;
  r.landmarks = vox.landmarks;
  r.region_voxels = vox.region_voxels;
  const std::vector<int> reg = regions_at_vertices(mesh, vox);
  const std::vector<double> area = vertex_areas(mesh);
  auto rmap = mesh.add_property_map<VertexIndex, int>(prop::region, -1).first;
  for (VertexIndex v : mesh.vertices()) {
    const int k = r.status == VertebraRegionsStatus::Ok ? reg[std::size_t(v)] : -1;
    rmap[v] = k;
    if (k >= 0) {
      r.region_area_mm2[std::size_t(k)] += area[std::size_t(v)];
      ++r.region_vertices[std::size_t(k)];
    } else if (r.status == VertebraRegionsStatus::Ok) {
      ++r.unassigned_vertices;
    }
  }
  return r;
}

std::vector<int> reference_regions_at_vertices(const Mesh& mesh, const LabelVolume& vertebrae, int label,
                                               const LabelVolume& reference,
                                               const std::array<std::vector<int>, 3>& reference_values) {
  if (!vertebrae.grid.same_as(reference.grid))
    throw InvalidInput("region agreement: the vertebra mask and the reference are on different grids: " +
                       vertebrae.grid.describe_difference(reference.grid));
  VertebraRegionVoxels ref;
  ref.grid = vertebrae.grid;
  ref.label_voxel.assign(vertebrae.data.size(), 0);
  ref.region.assign(vertebrae.data.size(), -1);
  std::int64_t n = 0;
  for (std::size_t p = 0; p < vertebrae.data.size(); ++p) {
    if (vertebrae.data[p] != label) continue;
    for (int k = 0; k < 3; ++k)
      for (int val : reference_values[std::size_t(k)])
        if (reference.data[p] == val) {
          ref.region[p] = std::int8_t(k);
          ref.label_voxel[p] = 1;
        }
    n += ref.label_voxel[p];
  }
  if (n == 0)
    throw InvalidInput("region agreement: label " + std::to_string(label) + " has no reference voxel");
  return regions_at_vertices(mesh, ref);
}

RegionAgreement region_agreement(const Mesh& mesh, const std::vector<int>& vertex_regions,
                                 const LabelVolume& vertebrae, int label, const LabelVolume& reference,
                                 const std::array<std::vector<int>, 3>& reference_values) {
  if (vertex_regions.size() != mesh.num_vertices())
    throw InvalidInput("region agreement: " + std::to_string(vertex_regions.size()) + " regions for " +
                       std::to_string(mesh.num_vertices()) + " vertices");
  const std::vector<int> truth =
      reference_regions_at_vertices(mesh, vertebrae, label, reference, reference_values);
  const std::vector<double> area = vertex_areas(mesh);
  RegionAgreement r;
  double agree = 0.0;
  for (std::size_t v = 0; v < truth.size(); ++v) {
    if (truth[v] < 0) {
      r.unmatched_area_mm2 += area[v];
      continue;
    }
    r.compared_area_mm2 += area[v];
    const int m = vertex_regions[v];
    if (m >= 0 && m <= 2) r.confusion_mm2[std::size_t(truth[v])][std::size_t(m)] += area[v];
    if (m == truth[v]) agree += area[v];
  }
  r.agreement = r.compared_area_mm2 > 0.0 ? agree / r.compared_area_mm2 : std::nan("");
  return r;
}

double region_agreement(const Mesh& mesh, const std::vector<int>& a, const std::vector<int>& b) {
  if (a.size() != mesh.num_vertices() || b.size() != mesh.num_vertices())
    throw InvalidInput("region agreement: the region vectors do not have one entry per vertex");
  const std::vector<double> area = vertex_areas(mesh);
  double agree = 0.0, total = 0.0;
  for (std::size_t v = 0; v < area.size(); ++v) {
    total += area[v];
    if (a[v] == b[v]) agree += area[v];
  }
  return total > 0.0 ? agree / total : std::nan("");
}

std::vector<int> vertex_regions_of(const Mesh& mesh) {
  const auto m = mesh.property_map<VertexIndex, int>(prop::region);
  if (!m.second) throw InvalidInput(std::string("the mesh has no ") + prop::region);
  std::vector<int> out(mesh.num_vertices(), -1);
  for (VertexIndex v : mesh.vertices()) out[std::size_t(v)] = m.first[v];
  return out;
}

}  // namespace osteomap
