#include "osteomap/algorithms/extract_surfaces.h"

#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Count_ratio_stop_predicate.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <numeric>
#include <stdexcept>

#include "internal/gaussian_smoothing.h"
#include "internal/mc_table.h"
#include "internal/mesh_measures.h"
#include "internal/union_find.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"

namespace osteomap {

namespace {

// ---------------------------------------------------------------------------------------------------------
// (label_boxes, label_checks.h: bounding boxes and voxel counts of every label, in one pass.)

// ---------------------------------------------------------------------------------------------------------
// The clamped scalar field of one label on its padded crop.
struct Field {
  Index3 lo;                     // volume index of crop voxel (0,0,0); may be negative (virtual padding)
  Index3 n;                      // crop size
  std::vector<float> f;          // field value, ≥ ½+m inside, ≤ ½−m outside
  std::vector<std::uint8_t> in;  // 1 where the voxel belongs to the label
  std::int64_t lin(std::int64_t i, std::int64_t j, std::int64_t k) const { return i + n[0] * (j + n[1] * k); }
};

Field make_field(const LabelVolume& v, int label, const LabelBox& box, const ExtractSurfacesOptions& o) {
  const std::int64_t pad =
      1 + (o.smoothing_sigma_vox > 0 ? std::int64_t(std::ceil(3.0 * o.smoothing_sigma_vox)) : 0);
  Field fd;
  for (int d = 0; d < 3; ++d) {
    fd.lo[std::size_t(d)] = box.lo[std::size_t(d)] - pad;
    fd.n[std::size_t(d)] = box.hi[std::size_t(d)] - box.lo[std::size_t(d)] + 1 + 2 * pad;
  }
  const std::size_t total = std::size_t(fd.n[0] * fd.n[1] * fd.n[2]);
  fd.in.assign(total, 0);
  fd.f.assign(total, 0.f);
  for (std::int64_t k = pad; k < fd.n[2] - pad; ++k)
    for (std::int64_t j = pad; j < fd.n[1] - pad; ++j) {
      const std::int32_t* row =
          &v.data[std::size_t(v.grid.linear_index(fd.lo[0] + pad, fd.lo[1] + j, fd.lo[2] + k))];
      const std::int64_t base = fd.lin(0, j, k);
      for (std::int64_t i = pad; i < fd.n[0] - pad; ++i)
        if (row[i - pad] == label) {
          fd.in[std::size_t(base + i)] = 1;
          fd.f[std::size_t(base + i)] = 1.f;
        }
    }
  // Zero beyond the crop, which is padded by the kernel radius: the same as smoothing the whole volume.
  if (o.smoothing_sigma_vox > 0)
    internal::gaussian_smooth(fd.f, fd.n, Vec3::Constant(o.smoothing_sigma_vox),
                              internal::SmoothingBorder::Zero, internal::SmoothingSum::Float, o.parallel);
  const float hi = float(0.5 + o.clamp_margin), lo = float(0.5 - o.clamp_margin);
  for (std::size_t t = 0; t < total; ++t)
    fd.f[t] = fd.in[t] ? std::max(fd.f[t], hi) : std::min(std::max(fd.f[t], 0.f), lo);
  return fd;
}

// ---------------------------------------------------------------------------------------------------------
// Marching cubes on the field → triangle soup in world mm.
struct Soup {
  std::vector<Vec3> points;
  std::vector<std::array<std::uint32_t, 3>> triangles;
};

// Vertex positions as affine functions of the iso-level c: point(c) = base + c · slope (world mm). The
// connectivity does not depend on c as long as c stays strictly between the clamp bounds ½ ± m.
struct IsoSoup {
  std::vector<Vec3> base, slope;
  std::vector<std::array<std::uint32_t, 3>> triangles;
  // Vertices [0, edge_vertices) lie on grid edges from voxel centre a to b: a, b − a, and +1 when a is the
  // label's voxel (moving toward b moves outward), −1 otherwise. The others are loop centroids: the means
  // of their loop's vertices (members in CSR form).
  std::size_t edge_vertices = 0;
  std::vector<Vec3> edge_a, edge_dir;
  std::vector<std::int8_t> outward;
  std::vector<std::uint32_t> member_begin{0}, members;
  Soup at(double c) const {
    Soup s;
    s.points.resize(base.size());
    for (std::size_t i = 0; i < base.size(); ++i) s.points[i] = base[i] + c * slope[i];
    s.triangles = triangles;
    return s;
  }
};

IsoSoup marching_cubes(const Field& fd, const Grid& grid) {
  const auto& table = internal::mc_table();
  const Index3& n = fd.n;
  const std::size_t total = std::size_t(n[0] * n[1] * n[2]);
  IsoSoup s;
  const Mat3 lin = grid.linear();
  std::array<std::vector<std::int32_t>, 3> edge_vertex;
  std::vector<Vec3> ipos;  // edge vertices in voxel-index space at iso-level ½ (independent of the affine)
  const std::int64_t step[3] = {1, n[0], n[0] * n[1]};
  // Vertices: one per grid edge whose end voxels differ.
  for (int axis = 0; axis < 3; ++axis) {
    auto& ev = edge_vertex[std::size_t(axis)];
    ev.assign(total, -1);
    for (std::int64_t k = 0; k < n[2] - (axis == 2); ++k)
      for (std::int64_t j = 0; j < n[1] - (axis == 1); ++j)
        for (std::int64_t i = 0; i < n[0] - (axis == 0); ++i) {
          const std::int64_t a = fd.lin(i, j, k), b = a + step[axis];
          if (fd.in[std::size_t(a)] == fd.in[std::size_t(b)]) continue;
          // t(c) = (c − fa) / (fb − fa) along the edge, strictly inside (0, 1) thanks to the clamp.
          const double fa = fd.f[std::size_t(a)], fb = fd.f[std::size_t(b)];
          Vec3 idx(double(fd.lo[0] + i), double(fd.lo[1] + j), double(fd.lo[2] + k));
          Vec3 dir = Vec3::Zero();
          dir[axis] = 1.0 / (fb - fa);
          ev[std::size_t(a)] = std::int32_t(s.base.size());
          s.base.push_back(grid.to_world(Vec3(idx - fa * dir)));
          s.slope.push_back(lin * dir);
          s.edge_a.push_back(grid.to_world(idx));
          Vec3 ip = idx;
          ip[axis] += (0.5 - fa) / (fb - fa);
          ipos.push_back(ip);
          s.edge_dir.push_back(lin.col(axis));
          s.outward.push_back(fd.in[std::size_t(a)] ? 1 : -1);
        }
  }
  s.edge_vertices = s.base.size();
  const bool reflect = grid.linear().determinant() < 0;
  auto emit = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    if (reflect) std::swap(b, c);
    s.triangles.push_back({a, b, c});
  };
  std::vector<std::uint32_t> ids;
  // col[i]: the cell corners of column i of the current cell row, at bits 0, 2, 4, 6 (corners with x offset
  // 0); the corners with x offset 1 are col[i + 1] << 1.
  std::vector<std::uint8_t> col(static_cast<std::size_t>(n[0]));
  const std::uint8_t* in = fd.in.data();
  for (std::int64_t k = 0; k + 1 < n[2]; ++k)
    for (std::int64_t j = 0; j + 1 < n[1]; ++j) {
      const std::int64_t row = fd.lin(0, j, k);
      bool any = false, all = true;
      for (std::int64_t i = 0; i < n[0]; ++i) {
        const std::int64_t a = row + i;
        const std::uint8_t c = std::uint8_t(in[a] | (in[a + step[1]] << 2) | (in[a + step[2]] << 4) |
                                            (in[a + step[1] + step[2]] << 6));
        col[std::size_t(i)] = c;
        any |= c != 0;
        all &= c == 0x55;
      }
      if (!any || all) continue;
      for (std::int64_t i = 0; i + 1 < n[0]; ++i) {
        const std::int64_t base = fd.lin(i, j, k);
        const int config = int(col[std::size_t(i)] | (col[std::size_t(i + 1)] << 1));
        if (config == 0 || config == 255) continue;
        for (const auto& loop : table[std::size_t(config)].loops) {
          ids.clear();
          for (std::uint8_t e : loop) {
            const int a = internal::kEdgeCorners[e][0];
            const int axis = e / 4;
            const std::int64_t corner =
                base + (a & 1) * step[0] + ((a >> 1) & 1) * step[1] + ((a >> 2) & 1) * step[2];
            ids.push_back(std::uint32_t(edge_vertex[std::size_t(axis)][std::size_t(corner)]));
          }
          if (ids.size() == 3) {
            emit(ids[0], ids[1], ids[2]);
          } else if (ids.size() == 4) {
            // Split along the shorter diagonal in voxel-index space at c = ½ (either split is valid: no three
            // vertices are collinear, since they lie strictly inside distinct edges of a convex cube). Index
            // space, not world: the choice must not flip when the affine changes by a rounding error (NIfTI
            // stores it in float32), and exact ties, frequent there, then always go the same way.
            const double d02 = (ipos[ids[0]] - ipos[ids[2]]).squaredNorm();
            const double d13 = (ipos[ids[1]] - ipos[ids[3]]).squaredNorm();
            if (d02 <= d13) {
              emit(ids[0], ids[1], ids[2]);
              emit(ids[0], ids[2], ids[3]);
            } else {
              emit(ids[1], ids[2], ids[3]);
              emit(ids[1], ids[3], ids[0]);
            }
          } else {
            // Fan around the loop's centroid, which lies strictly inside the cube.
            Vec3 cb = Vec3::Zero(), cs = Vec3::Zero();
            for (auto id : ids) {
              cb += s.base[id];
              cs += s.slope[id];
            }
            const auto cid = std::uint32_t(s.base.size());
            s.base.push_back(cb / double(ids.size()));
            s.slope.push_back(cs / double(ids.size()));
            s.members.insert(s.members.end(), ids.begin(), ids.end());
            s.member_begin.push_back(std::uint32_t(s.members.size()));
            for (std::size_t t = 0; t < ids.size(); ++t) emit(cid, ids[t], ids[(t + 1) % ids.size()]);
          }
        }
      }
    }
  return s;
}

// The iso-level c in [lo, hi] at which the enclosed volume equals `target` (mm³), or the bound nearest to it.
// 6·V(c) = Σ det(p1(c), p2(c), p3(c)) is a cubic polynomial in c (each p is affine in c): its coefficients
// are accumulated in one pass, then the root is found by bisection (V decreases as c grows).
double volume_preserving_iso(const IsoSoup& s, double target, double lo, double hi) {
  if (s.triangles.empty()) return 0.5;
  const Vec3 ref = s.base[s.triangles[0][0]] + 0.5 * s.slope[s.triangles[0][0]];  // for conditioning
  double k[4] = {0, 0, 0, 0};
  using internal::signed_volume6;
  for (const auto& t : s.triangles) {
    const Vec3 a1 = s.base[t[0]] - ref, a2 = s.base[t[1]] - ref, a3 = s.base[t[2]] - ref;
    const Vec3 &b1 = s.slope[t[0]], &b2 = s.slope[t[1]], &b3 = s.slope[t[2]];
    k[0] += signed_volume6(a1, a2, a3);
    k[1] += signed_volume6(b1, a2, a3) + signed_volume6(a1, b2, a3) + signed_volume6(a1, a2, b3);
    k[2] += signed_volume6(b1, b2, a3) + signed_volume6(b1, a2, b3) + signed_volume6(a1, b2, b3);
    k[3] += signed_volume6(b1, b2, b3);
  }
  auto vol = [&](double c) { return (k[0] + c * (k[1] + c * (k[2] + c * k[3]))) / 6.0; };
  if (vol(lo) <= target) return lo;
  if (vol(hi) >= target) return hi;
  for (int it = 0; it < 60; ++it) {
    const double m = 0.5 * (lo + hi);
    (vol(m) > target ? lo : hi) = m;
  }
  return 0.5 * (lo + hi);
}

// Constrained smoothing: every edge vertex slides along its own grid edge (parameter t in [ε, 1 − ε], so
// the voxel centres stay on their side and no face degenerates) toward the projection of the mean of its
// neighbours; loop centroids follow their loops. Then, optionally, all edge vertices move by the same δ
// outward (clamped) so that the enclosed volume equals `target`.
struct EdgeRelaxation {
  const IsoSoup& s;
  std::vector<double> t;  // per edge vertex
  static constexpr double eps = 0.02;

  EdgeRelaxation(const IsoSoup& soup, const Soup& start) : s(soup), t(soup.edge_vertices) {
    for (std::size_t v = 0; v < t.size(); ++v)
      t[v] = std::clamp((start.points[v] - s.edge_a[v]).dot(s.edge_dir[v]) / s.edge_dir[v].squaredNorm(), eps,
                        1 - eps);
  }
  void positions(const std::vector<double>& tv, std::vector<Vec3>& p) const {
    p.resize(s.base.size());
    for (std::size_t v = 0; v < tv.size(); ++v) p[v] = s.edge_a[v] + tv[v] * s.edge_dir[v];
    for (std::size_t c = 0; c + 1 < s.member_begin.size(); ++c) {
      Vec3 m = Vec3::Zero();
      for (std::uint32_t q = s.member_begin[c]; q < s.member_begin[c + 1]; ++q) m += p[s.members[q]];
      p[s.edge_vertices + c] = m / double(s.member_begin[c + 1] - s.member_begin[c]);
    }
  }
  void relax(int iterations, double lambda) {
    if (iterations <= 0) return;
    // Neighbours through the triangles (each edge of a closed surface is seen twice: uniform weights).
    std::vector<std::uint32_t> begin(s.base.size() + 1, 0), nb;
    for (const auto& tr : s.triangles)
      for (int c = 0; c < 3; ++c) begin[tr[std::size_t(c)] + 1] += 2;
    for (std::size_t v = 0; v < s.base.size(); ++v) begin[v + 1] += begin[v];
    nb.resize(begin.back());
    std::vector<std::uint32_t> fill(begin.begin(), begin.end() - 1);
    for (const auto& tr : s.triangles)
      for (int c = 0; c < 3; ++c) {
        const auto v = tr[std::size_t(c)];
        nb[fill[v]++] = tr[std::size_t((c + 1) % 3)];
        nb[fill[v]++] = tr[std::size_t((c + 2) % 3)];
      }
    std::vector<Vec3> p;
    std::vector<double> next(t.size());
    for (int it = 0; it < iterations; ++it) {
      positions(t, p);
      for (std::size_t v = 0; v < t.size(); ++v) {
        Vec3 m = Vec3::Zero();
        for (std::uint32_t q = begin[v]; q < begin[v + 1]; ++q) m += p[nb[q]];
        m /= double(begin[v + 1] - begin[v]);
        const double target =
            std::clamp((m - s.edge_a[v]).dot(s.edge_dir[v]) / s.edge_dir[v].squaredNorm(), eps, 1 - eps);
        next[v] = t[v] + lambda * (target - t[v]);
      }
      t.swap(next);
    }
  }
  double volume(const std::vector<double>& tv, std::vector<Vec3>& p) const {
    positions(tv, p);
    return internal::enclosed_volume(p, s.triangles, p.empty() ? Vec3::Zero() : p[0]);
  }
  std::vector<double> shifted(double delta) const {
    std::vector<double> out(t.size());
    for (std::size_t v = 0; v < t.size(); ++v) out[v] = std::clamp(t[v] + delta * s.outward[v], eps, 1 - eps);
    return out;
  }
  // Regula falsi (Illinois) on V(δ) − target, δ in [−1, 1]; V grows with δ.
  void match_volume(double target) {
    std::vector<Vec3> p;
    double a = -1, b = 1;
    double fa = volume(shifted(a), p) - target, fb = volume(shifted(b), p) - target;
    if (fa >= 0) {
      t = shifted(a);
      return;
    }
    if (fb <= 0) {
      t = shifted(b);
      return;
    }
    int side = 0;
    double c = 0;
    for (int it = 0; it < 60; ++it) {
      c = (a * fb - b * fa) / (fb - fa);
      const double fc = volume(shifted(c), p) - target;
      if (std::abs(fc) <= 1e-9 * std::abs(target)) break;
      if ((fc < 0) == (fa < 0)) {
        a = c;
        fa = fc;
        if (side == -1) fb *= 0.5;
        side = -1;
      } else {
        b = c;
        fb = fc;
        if (side == 1) fa *= 0.5;
        side = 1;
      }
    }
    t = shifted(c);
  }
  Soup soup() const {
    Soup out;
    positions(t, out.points);
    out.triangles = s.triangles;
    return out;
  }
};

// A volume for a warning: one decimal ("0.5"), so that a one-voxel island is not "0", and two significant
// digits below 0.05 ("0.012": the inner shell of a one-voxel hole of a 1.5 mm mask is not "0.0").
std::string mm3(double v) {
  char b[32];
  std::snprintf(b, sizeof b, v != 0.0 && std::abs(v) < 0.05 ? "%.2g" : "%.1f", v);
  return b;
}

// The components of a soup (points joined by triangles) and their enclosed volumes (×6; a closed cavity,
// an inner shell, has a negative one).
struct SoupComponents {
  internal::UnionFind uf;
  std::map<std::size_t, double> vol6;  // root → 6 × signed volume
  explicit SoupComponents(const Soup& s) : uf(s.points.size()) {
    for (const auto& t : s.triangles) {
      uf.unite(t[0], t[1]);
      uf.unite(t[0], t[2]);
    }
    for (const auto& t : s.triangles)
      vol6[uf.find(t[0])] += internal::signed_volume6(s.points[t[0]], s.points[t[1]], s.points[t[2]]);
  }
};

// Keeps the triangles of the components `keep` says yes to (by root); drops unused points.
template <class Keep>
void keep_components(Soup& s, SoupComponents& comp, Keep keep) {
  std::vector<std::int64_t> remap(s.points.size(), -1);
  Soup out;
  for (const auto& t : s.triangles) {
    if (!keep(comp.uf.find(t[0]))) continue;
    std::array<std::uint32_t, 3> nt;
    for (int c = 0; c < 3; ++c) {
      auto& r = remap[t[std::size_t(c)]];
      if (r < 0) {
        r = std::int64_t(out.points.size());
        out.points.push_back(s.points[t[std::size_t(c)]]);
      }
      nt[std::size_t(c)] = std::uint32_t(r);
    }
    out.triangles.push_back(nt);
  }
  s = std::move(out);
}

// Builds the halfedge structure directly (linear time): every directed edge a→b of a closed 2-manifold soup
// has exactly one twin b→a, found in b's short list of outgoing edges (vertex-indexed CSR arrays).
std::shared_ptr<Mesh> to_mesh(const Soup& s, int label) {
  const std::size_t nv = s.points.size(), nf = s.triangles.size();
  auto fail = [label](const char* what) {
    return std::logic_error("label " + std::to_string(label) + ": marching cubes produced " + what);
  };
  std::vector<std::uint32_t> offset(nv + 1, 0);
  for (const auto& t : s.triangles)
    for (int c = 0; c < 3; ++c) ++offset[t[std::size_t(c)] + 1];
  for (std::size_t v = 0; v < nv; ++v) offset[v + 1] += offset[v];
  std::vector<std::uint32_t> fill(offset.begin(), offset.end() - 1);
  std::vector<std::uint32_t> out_slot(3 * nf);  // CSR position → directed edge slot 3f + c (edge t[c]→t[c+1])
  for (std::size_t f = 0; f < nf; ++f)
    for (int c = 0; c < 3; ++c)
      out_slot[fill[s.triangles[f][std::size_t(c)]]++] = std::uint32_t(3 * f + std::size_t(c));
  auto target = [&](std::uint32_t slot) { return s.triangles[slot / 3][(slot % 3 + 1) % 3]; };
  auto source = [&](std::uint32_t slot) { return s.triangles[slot / 3][slot % 3]; };

  if (nf % 2) throw fail("an odd number of faces");
  auto mesh = std::make_shared<Mesh>();
  mesh->resize(Mesh::size_type(nv), Mesh::size_type(3 * nf / 2), Mesh::size_type(nf));
  for (std::size_t v = 0; v < nv; ++v)
    mesh->point(VertexIndex(Mesh::size_type(v))) = Point3(s.points[v][0], s.points[v][1], s.points[v][2]);
  std::vector<HalfedgeIndex> he(3 * nf, HalfedgeIndex());
  Mesh::size_type next_edge = 0;
  for (std::uint32_t slot = 0; slot < 3 * nf; ++slot) {
    if (he[slot] != HalfedgeIndex()) continue;
    const std::uint32_t a = source(slot), b = target(slot);
    std::uint32_t twin = std::uint32_t(-1);
    for (std::uint32_t q = offset[b]; q < offset[b + 1]; ++q)
      if (target(out_slot[q]) == a) {
        if (twin != std::uint32_t(-1)) throw fail("a non-manifold edge");
        twin = out_slot[q];
      }
    if (twin == std::uint32_t(-1)) throw fail("a border edge");
    if (he[twin] != HalfedgeIndex()) throw fail("a doubly used edge");
    if (next_edge == 3 * nf / 2) throw fail("too many edges");
    const HalfedgeIndex h(2 * next_edge++);  // h: a→b, its opposite b→a
    mesh->set_target(h, VertexIndex(b));
    mesh->set_target(mesh->opposite(h), VertexIndex(a));
    he[slot] = h;
    he[twin] = mesh->opposite(h);
  }
  for (std::size_t f = 0; f < nf; ++f) {
    const FaceIndex fi(static_cast<Mesh::size_type>(f));
    for (int c = 0; c < 3; ++c) {
      const HalfedgeIndex h = he[3 * f + std::size_t(c)];
      mesh->set_face(h, fi);
      mesh->set_next(h, he[3 * f + std::size_t((c + 1) % 3)]);
      mesh->set_halfedge(mesh->target(h), h);
    }
    mesh->set_halfedge(fi, he[3 * f]);
  }
  return mesh;
}

void postprocess(Mesh& mesh, const ExtractSurfacesOptions& o) {
  namespace SMS = CGAL::Surface_mesh_simplification;
  if (o.decimate_ratio < 1.0) {
    SMS::Count_ratio_stop_predicate<Mesh> stop(o.decimate_ratio);
    SMS::edge_collapse(mesh, stop);
    mesh.collect_garbage();
  }
  if (o.remesh_edge_mm > 0.0) {
    CGAL::Polygon_mesh_processing::isotropic_remeshing(faces(mesh), o.remesh_edge_mm, mesh);
    mesh.collect_garbage();
  }
}

void validate(const ExtractSurfacesOptions& o) {
  if (!(o.smoothing_sigma_vox >= 0.0 && o.smoothing_sigma_vox <= 5.0))
    throw InvalidInput("smoothing sigma must be in [0, 5] voxels, got " +
                       std::to_string(o.smoothing_sigma_vox));
  if (!(o.clamp_margin > 0.0 && o.clamp_margin < 0.5))
    throw InvalidInput("clamp margin must be in (0, 0.5), got " + std::to_string(o.clamp_margin));
  if (!(o.decimate_ratio > 0.0 && o.decimate_ratio <= 1.0))
    throw InvalidInput("decimation ratio must be in (0, 1], got " + std::to_string(o.decimate_ratio));
  if (!(o.remesh_edge_mm >= 0.0 && std::isfinite(o.remesh_edge_mm)))
    throw InvalidInput("remeshing edge length must be ≥ 0 mm");
}

}  // namespace

// -----------------------------------------------------------------------------------------------------------
std::vector<int> labels_present(const LabelVolume& labels) {
  std::vector<int> out;
  for (const auto& [l, b] : label_boxes(labels)) out.push_back(l);
  return out;
}

SurfaceStats surface_stats(const Mesh& mesh) {
  SurfaceStats st;
  st.vertices = std::int64_t(mesh.number_of_vertices());
  st.faces = std::int64_t(mesh.number_of_faces());
  const internal::MeshTriangles mt =
      internal::mesh_triangles(mesh, internal::FirstCorner::Target, "surface_stats");
  internal::UnionFind uf(mesh.num_vertices());
  double area = 0.0;
  for (const internal::Triangle& t : mt.tri) {
    uf.unite(t[0], t[1]);
    uf.unite(t[0], t[2]);
    area += internal::triangle_area(mt.point[t[0]], mt.point[t[1]], mt.point[t[2]]);
  }
  const double volume = internal::enclosed_volume(mt.point, mt.tri, Vec3::Zero());
  std::map<std::size_t, int> comps;
  for (auto v : mesh.vertices()) comps.emplace(uf.find(std::size_t(v)), 0);
  st.area_mm2 = area;
  st.volume_mm3 = volume;
  st.components = int(comps.size());
  const std::int64_t edges = std::int64_t(mesh.number_of_edges());
  const std::int64_t chi = st.vertices - edges + st.faces;
  st.genus = int((2 * std::int64_t(st.components) - chi) / 2);
  return st;
}

ExtractSurfacesResult extract_surfaces(const LabelVolume& labels, const ExtractSurfacesOptions& options) {
  validate(options);
  if (labels.grid.size() == 0 || labels.data.size() != std::size_t(labels.grid.size()))
    throw InvalidInput("label map is empty or its data does not match its grid");
  return extract_surfaces(labels, label_boxes(labels), options);
}

ExtractSurfacesResult extract_surfaces(const LabelVolume& labels, const std::map<int, LabelBox>& boxes,
                                       const ExtractSurfacesOptions& options) {
  validate(options);
  if (labels.grid.size() == 0 || labels.data.size() != std::size_t(labels.grid.size()))
    throw InvalidInput("label map is empty or its data does not match its grid");
  std::vector<int> wanted = options.labels;
  if (wanted.empty()) {
    for (const auto& [l, b] : boxes) wanted.push_back(l);
    if (wanted.empty()) throw InvalidInput("label map contains no non-zero label");
  }
  std::sort(wanted.begin(), wanted.end());
  wanted.erase(std::unique(wanted.begin(), wanted.end()), wanted.end());
  ExtractSurfacesResult result;
  for (int l : wanted)
    if (!boxes.count(l)) {
      if (!options.skip_absent_labels)
        throw InvalidInput("label " + std::to_string(l) + " is absent from the label map");
      result.warnings.push_back("label " + std::to_string(l) +
                                " was requested but is absent from the label map: no surface");
    }
  wanted.erase(std::remove_if(wanted.begin(), wanted.end(), [&](int l) { return !boxes.count(l); }),
               wanted.end());
  if (wanted.empty()) throw InvalidInput("none of the requested labels is present in the label map");

  result.surfaces.resize(wanted.size());
  auto work = [&](std::size_t idx) {
    const int l = wanted[idx];
    const LabelBox& box = boxes.at(l);
    const IsoSoup iso = marching_cubes(make_field(labels, l, box, options), labels.grid);
    const double voxel_volume = double(box.voxels) * labels.grid.voxel_volume();
    const double c = options.preserve_volume
                         ? volume_preserving_iso(iso, voxel_volume, 0.5 - 0.5 * options.clamp_margin,
                                                 0.5 + 0.5 * options.clamp_margin)
                         : 0.5;
    Soup soup = iso.at(c);
    if (options.relax_iterations > 0) {
      EdgeRelaxation relax(iso, soup);
      relax.relax(options.relax_iterations, 0.5);
      if (options.preserve_volume) relax.match_volume(voxel_volume);
      soup = relax.soup();
    }
    LabelSurface& out = result.surfaces[idx];
    {
      SoupComponents comp(soup);
      std::size_t best = 0, islands = 0, cavities = 0;
      double best_vol = -1, cavity_vol = 0, island_vol = 0;
      for (const auto& [root, v] : comp.vol6) {
        if (v < 0) {
          ++cavities;
          cavity_vol -= v / 6;
        } else {
          ++islands;
          island_vol += v / 6;
        }
        if (v > best_vol) {
          best_vol = v;
          best = root;
        }
      }
      const std::string name = "label " + std::to_string(l) + ": ";
      if (islands > 1 && !options.largest_component_only)
        out.warnings.push_back(
            name + std::to_string(islands) + " components (the largest " + mm3(best_vol / 6) +
            " mm^3, the others " + mm3(island_vol - best_vol / 6) +
            " mm^3): islands enter the surface (largest_component_only keeps the largest)");
      if (cavities > 0 && !options.largest_component_only && !options.fill_cavities)
        out.warnings.push_back(name + std::to_string(cavities) + " closed cavities (inner shells, " +
                               mm3(cavity_vol) +
                               " mm^3): internal and external swap on them (fill_cavities drops them)");
      if (options.largest_component_only && comp.vol6.size() > 1)
        keep_components(soup, comp, [&](std::size_t root) { return root == best; });
      else if (options.fill_cavities && cavities > 0)
        keep_components(soup, comp, [&](std::size_t root) { return comp.vol6.at(root) >= 0; });
      else
        out.cavities = int(cavities);
    }
    out.label = l;
    out.mesh = to_mesh(soup, l);
    postprocess(*out.mesh, options);
    out.stats = surface_stats(*out.mesh);
    out.stats.voxels = box.voxels;
    out.stats.voxel_volume_mm3 = voxel_volume;
    out.iso_level = c;
  };
  if (options.parallel) {
    // Largest labels first, one label per task (each into its own slot: the same result in any order): a
    // hip bone is a fifth of a whole-body mask's work, and started last it would run alone at the end. The
    // smoothing inside a label is parallel too.
    std::vector<std::size_t> order(wanted.size());
    std::iota(order.begin(), order.end(), std::size_t(0));
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return boxes.at(wanted[a]).voxels > boxes.at(wanted[b]).voxels;
    });
    std::atomic<std::size_t> next{0};
    tbb::task_group tg;
    for (int w = 0; w < tbb::this_task_arena::max_concurrency(); ++w)
      tg.run([&] {
        for (std::size_t i; (i = next.fetch_add(1)) < order.size();) work(order[i]);
      });
    tg.wait();
  } else
    for (std::size_t i = 0; i < wanted.size(); ++i) work(i);
  return result;
}

}  // namespace osteomap
