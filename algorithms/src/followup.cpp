// Follow-up analysis: per-bone registration, geometry and texture change, integrated scores, erosion sites.
#include "osteomap/algorithms/followup.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <unordered_map>

#include "internal/vertex_normals.h"
#include "osteomap/algorithms/functional_regions.h"  // vertex_areas
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/core/statistics.h"

namespace osteomap {

namespace {

constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void require_unit_range(const ImageVolume& img, const char* role) {
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (float v : img.data) {
    if (!std::isfinite(v)) throw InvalidInput("a non-finite intensity", role);
    lo = std::min(lo, v), hi = std::max(hi, v);
  }
  if (lo < -1e-6f || hi > 1.0f + 1e-6f) {
    char b[160];
    std::snprintf(b, sizeof b, "intensities span [%g, %g], not [0, 1]: normalise it first", double(lo),
                  double(hi));
    throw InvalidInput(b, role);
  }
}

//! 5th and 95th percentiles (type 7, statistics.h; up to 8ad22fd the nearest order statistic) of the voxels
//! in the bounding box of every bone, padded by 10 mm.
std::pair<double, double> bone_window_percentiles(const ImageVolume& img, const LabelVolume& labels) {
  const Grid& g = labels.grid;
  Index3 lo{g.nx(), g.ny(), g.nz()}, hi{-1, -1, -1};
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        if (labels.at(i, j, k) != 0) {
          lo = {std::min(lo[0], i), std::min(lo[1], j), std::min(lo[2], k)};
          hi = {std::max(hi[0], i), std::max(hi[1], j), std::max(hi[2], k)};
        }
  const Vec3 sp = g.spacing();
  std::vector<float> v;
  for (int a = 0; a < 3; ++a) {
    const std::int64_t pad = std::int64_t(std::ceil(10.0 / sp[a]));
    lo[a] = std::max<std::int64_t>(0, lo[a] - pad);
    hi[a] = std::min<std::int64_t>(g.dims()[a] - 1, hi[a] + pad);
  }
  for (std::int64_t k = lo[2]; k <= hi[2]; ++k)
    for (std::int64_t j = lo[1]; j <= hi[1]; ++j)
      for (std::int64_t i = lo[0]; i <= hi[0]; ++i) v.push_back(img.at(i, j, k));
  const std::vector<double> q = quantiles_in_place(v, {0.05, 0.95});  // statistics.h (type 7)
  return {q[0], q[1]};
}

std::string format_option(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

std::string eps_name(double e) {
  char b[64];
  std::snprintf(b, sizeof b, "%s%g", prop::followup_eps_prefix, e);
  return b;
}

//! Grey levels of the external criterion (or the normal profile) on the mesh's vertices.
std::vector<float> external_intensity(Mesh& mesh, const ImageVolume& img, const FollowupOptions& o) {
  MapTextureOptions mo;
  mo.criteria = {o.texture == FollowupTexture::External ? MapCriterion::External : MapCriterion::Normal};
  mo.search_radius_mm = o.search_radius_mm;
  mo.normal = o.normal;
  mo.inside.check_self_intersections = false;  // surfaces from extract_surfaces
  const std::vector<std::string> before = mesh.properties<VertexIndex>();
  map_texture(mesh, img, mo);
  const auto m = mesh.property_map<VertexIndex, float>(hu_property(mo.criteria.front()));
  std::vector<float> out(mesh.number_of_vertices());
  for (VertexIndex v : mesh.vertices()) out[std::size_t(v)] = m.first[v];
  // Scratch: the follow-up meshes carry only the documented properties (v:intensity_* hold these values).
  for (const std::string& name : mesh.properties<VertexIndex>())
    if (std::find(before.begin(), before.end(), name) == before.end()) {
      if (auto f = mesh.property_map<VertexIndex, float>(name); f.second)
        mesh.remove_property_map(f.first);
      else if (auto i = mesh.property_map<VertexIndex, int>(name); i.second)
        mesh.remove_property_map(i.first);
      else if (auto n = mesh.property_map<VertexIndex, Vector3>(name); n.second)
        mesh.remove_property_map(n.first);
    }
  return out;
}

//! Connected patches (edge-connected) of the vertices with `candidate` set, of area ≥ min_site_area_mm2,
//! maximum score ≥ min_peak and (when `depth_voxels` is given: the loss per vertex in voxels along its
//! normal) maximum depth in voxels ≥ min_depth_voxels, by decreasing area; `score` gives each site its mean
//! and maximum. Replaces b.sites; site_of (when given) receives each vertex's site id, 0 for none.
void find_sites(FollowupBone& b, const Mesh& m, const std::vector<float>& score,
                const std::vector<std::uint8_t>& candidate, double min_peak, const FollowupOptions& o,
                std::vector<int>* site_of = nullptr, const std::vector<double>* depth_voxels = nullptr,
                double min_depth_voxels = -std::numeric_limits<double>::infinity()) {
  b.sites.clear();
  const auto d = m.property_map<VertexIndex, float>(prop::dist_followup_mm).first;
  const std::vector<double> area = vertex_areas(m);
  const std::size_t n = m.num_vertices();
  std::vector<int> comp(n, -1);
  std::vector<std::vector<VertexIndex>> members;
  std::vector<VertexIndex> queue;
  for (VertexIndex s : m.vertices()) {
    const std::size_t si = std::size_t(s);
    if (comp[si] >= 0 || !candidate[si]) continue;
    ErosionSite site;
    site.bone = b.label;
    comp[si] = 1;
    queue.assign(1, s);
    double sum_score = 0;
    double depth_peak = -std::numeric_limits<double>::infinity();
    site.max_depth_mm = -std::numeric_limits<double>::infinity();
    site.max_score = -std::numeric_limits<double>::infinity();
    for (std::size_t q = 0; q < queue.size(); ++q) {
      const VertexIndex v = queue[q];
      const std::size_t vi = std::size_t(v);
      const double a = area[vi];
      const auto& p = m.point(v);
      site.area_mm2 += a;
      site.centroid_mm += a * Vec3(p.x(), p.y(), p.z());
      site.max_depth_mm = std::max(site.max_depth_mm, -double(d[v]));
      site.volume_mm3 += a * std::max(0.0, -double(d[v]));
      site.max_score = std::max(site.max_score, double(score[vi]));
      sum_score += score[vi];
      if (depth_voxels) depth_peak = std::max(depth_peak, (*depth_voxels)[vi]);
      ++site.vertices;
      for (VertexIndex w : CGAL::vertices_around_target(m.halfedge(v), m)) {
        const std::size_t wi = std::size_t(w);
        if (comp[wi] < 0 && candidate[wi]) {
          comp[wi] = 1;
          queue.push_back(w);
        }
      }
    }
    if (site.area_mm2 < o.min_site_area_mm2 || site.max_score < min_peak) continue;
    if (depth_voxels && !(depth_peak >= min_depth_voxels)) continue;
    if (depth_voxels) site.max_depth_voxels = std::max(0.0, depth_peak);
    site.centroid_mm /= site.area_mm2;
    site.mean_score = sum_score / double(site.vertices);
    b.sites.push_back(site);
    members.push_back(queue);
  }
  std::vector<std::size_t> order(b.sites.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t x, std::size_t y) { return b.sites[x].area_mm2 > b.sites[y].area_mm2; });
  std::vector<ErosionSite> sorted;
  if (site_of) site_of->assign(n, 0);
  for (std::size_t i = 0; i < order.size(); ++i) {
    sorted.push_back(b.sites[order[i]]);
    sorted.back().id = int(i + 1);
    if (site_of)
      for (VertexIndex v : members[order[i]]) (*site_of)[std::size_t(v)] = int(i + 1);
  }
  b.sites = std::move(sorted);
}

//! Marks the vertices within r_mm (Euclidean) of any vertex with mark set.
std::vector<std::uint8_t> near_marked(const Mesh& m, const std::vector<int>& mark, double r_mm) {
  std::vector<std::uint8_t> out(m.num_vertices(), 0);
  if (!(r_mm > 0)) {
    for (VertexIndex v : m.vertices()) out[std::size_t(v)] = mark[std::size_t(v)] != 0;
    return out;
  }
  auto cell = [&](const Vec3& p) {
    return std::array<std::int64_t, 3>{std::int64_t(std::floor(p[0] / r_mm)),
                                       std::int64_t(std::floor(p[1] / r_mm)),
                                       std::int64_t(std::floor(p[2] / r_mm))};
  };
  auto key = [](const std::array<std::int64_t, 3>& c) {
    return (std::uint64_t(c[0]) * 73856093u) ^ (std::uint64_t(c[1]) * 19349663u) ^
           (std::uint64_t(c[2]) * 83492791u);
  };
  std::unordered_map<std::uint64_t, std::vector<Vec3>> grid;
  for (VertexIndex v : m.vertices())
    if (mark[std::size_t(v)]) {
      const auto& q = m.point(v);
      const Vec3 p(q.x(), q.y(), q.z());
      grid[key(cell(p))].push_back(p);
    }
  for (VertexIndex v : m.vertices()) {
    const auto& q = m.point(v);
    const Vec3 p(q.x(), q.y(), q.z());
    const auto c = cell(p);
    bool hit = false;
    for (int dz = -1; dz <= 1 && !hit; ++dz)
      for (int dy = -1; dy <= 1 && !hit; ++dy)
        for (int dx = -1; dx <= 1 && !hit; ++dx) {
          const auto it = grid.find(key({c[0] + dx, c[1] + dy, c[2] + dz}));
          if (it == grid.end()) continue;
          for (const Vec3& s : it->second)
            if ((s - p).squaredNorm() <= r_mm * r_mm) {
              hit = true;
              break;
            }
        }
    out[std::size_t(v)] = hit;
  }
  return out;
}

//! Quantile q ∈ [0, 1] of the finite values, linear between order statistics (NaN when there are none).
double quantile(std::vector<double> v, double q) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const double pos = q * double(v.size() - 1);
  const std::size_t lo = std::size_t(std::floor(pos)), hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - double(lo)) * (v[hi] - v[lo]);
}

//! The noise-calibrated cues of a bone and its evidence sites, in two rounds. Round 0: the cues' noise from
//! every vertex, the candidate patches (vertices with evidence ≥ site_evidence and z_g ≥ site_min_loss_z,
//! area ≥ min_site_area_mm2); the background = the vertices farther than noise_exclusion_mm from all of them.
//! Round 1: the noise from the background, the candidate patches again, and the sites = those whose peak
//! evidence reaches site_peak_factor × the site_noise_quantile of the evidence over the background and whose
//! loss reaches site_min_depth_voxels × resolution_mm (the voxel's extent along the normal) somewhere.
void evidence_and_sites(FollowupBone& b, Mesh& fu, const std::vector<double>& loss,
                        const std::vector<double>& tex, const std::vector<double>& external,
                        const std::vector<float>& paper_score, const std::vector<double>& resolution_mm,
                        const FollowupOptions& o) {
  const std::size_t n = fu.num_vertices();
  const bool use_external = !external.empty();
  std::vector<double> zg(n, kNaN), zt(n, kNaN), za(use_external ? n : 0, kNaN);
  // A texture cue's noise over the background (none when it has no finite value there) and its z.
  auto texture_noise = [&](const std::vector<double>& v) {
    for (double x : v)
      if (std::isfinite(x)) return robust_noise(v, o.min_texture_sigma);
    return CueNoise{};
  };
  auto z_of = [](double x, const CueNoise& c) {
    return std::isfinite(x) && c.vertices > 0 ? (x - c.median) / c.sigma : kNaN;
  };
  // Two measurements of one change, each in its own noise units; a missing one counts as no change.
  auto positive = [](double z) { return std::isfinite(z) ? std::max(0.0, z) : 0.0; };
  std::vector<float> ev(n, kNaNf);
  std::vector<std::uint8_t> cand(n, 0), background(n, 1);
  std::vector<int> site_of(n, 0);
  for (int round = 0; round < 2; ++round) {
    std::vector<double> l, t, a;
    for (VertexIndex v : fu.vertices()) {
      const std::size_t i = std::size_t(v);
      if (!background[i]) continue;
      l.push_back(loss[i]);
      t.push_back(tex[i]);
      if (use_external) a.push_back(external[i]);
    }
    if (l.size() < n / 4) break;  // most of the bone changed: keep the estimate from every vertex
    b.loss_noise = robust_noise(l, o.min_loss_sigma_mm);
    b.texture_noise = texture_noise(t);
    b.external_noise = texture_noise(a);
    b.max_evidence = 0;
    for (VertexIndex v : fu.vertices()) {
      const std::size_t i = std::size_t(v);
      zg[i] = (loss[i] - b.loss_noise.median) / b.loss_noise.sigma;
      zt[i] = z_of(tex[i], b.texture_noise);
      double z_texture = zt[i];
      if (use_external) {
        za[i] = z_of(external[i], b.external_noise);
        z_texture =
            std::isfinite(zt[i]) || std::isfinite(za[i]) ? 0.5 * (positive(zt[i]) + positive(za[i])) : kNaN;
      }
      const double e = loss_evidence(zg[i], z_texture, o.evidence_gate_z);
      ev[i] = float(e);
      b.max_evidence = std::max(b.max_evidence, e);
      cand[i] = e >= o.site_evidence && zg[i] >= o.site_min_loss_z;
    }
    FollowupBone patches;
    find_sites(patches, fu, ev, cand, -std::numeric_limits<double>::infinity(), o, &site_of);
    if (round == 0) {
      const std::vector<std::uint8_t> near = near_marked(fu, site_of, o.noise_exclusion_mm);
      for (std::size_t i = 0; i < n; ++i) background[i] = !near[i];
    }
  }
  std::vector<double> e_bg;
  for (VertexIndex v : fu.vertices())
    if (background[std::size_t(v)]) e_bg.push_back(ev[std::size_t(v)]);
  if (e_bg.size() < n / 4)
    for (VertexIndex v : fu.vertices()) e_bg.push_back(ev[std::size_t(v)]);
  b.evidence_noise_quantile = quantile(e_bg, o.site_noise_quantile);
  b.site_peak_threshold = std::max(o.site_evidence, o.site_peak_factor * b.evidence_noise_quantile);
  if (o.site_score == SiteScore::Evidence) {
    // Bone was lost deeper than the masks can place a surface. A layer of voxels that flips at a flat face
    // (the top slice of a bone moved by a fraction of a slice) is a loss of up to one voxel along the normal;
    // a change of grey levels there (an oedema under the cortex) raises the evidence of such a patch.
    std::vector<double> depth_voxels(n);
    for (std::size_t i = 0; i < n; ++i) depth_voxels[i] = loss[i] / resolution_mm[i];
    find_sites(b, fu, ev, cand, b.site_peak_threshold, o, &site_of, &depth_voxels, o.site_min_depth_voxels);
    // Each site keeps only its vertices with evidence ≥ site_extent_fraction × its peak: two erosions joined
    // by a band of registration residue come apart, each part that still reaches the threshold a site.
    std::vector<std::uint8_t> core(n, 0);
    for (VertexIndex v : fu.vertices()) {
      const std::size_t i = std::size_t(v);
      if (site_of[i] > 0)
        core[i] = ev[i] >= o.site_extent_fraction * b.sites[std::size_t(site_of[i] - 1)].max_score;
    }
    find_sites(b, fu, ev, core, b.site_peak_threshold, o, &site_of, &depth_voxels, o.site_min_depth_voxels);
  } else {
    std::vector<std::uint8_t> c(n, 0);
    for (std::size_t i = 0; i < n; ++i) c[i] = paper_score[i] >= o.site_threshold;
    find_sites(b, fu, paper_score, c, -std::numeric_limits<double>::infinity(), o, &site_of);
  }
  auto pzg = fu.add_property_map<VertexIndex, float>(prop::geom_z, kNaNf).first;
  auto pzt = fu.add_property_map<VertexIndex, float>(prop::tex_change_z, kNaNf).first;
  auto pev = fu.add_property_map<VertexIndex, float>(prop::followup_evidence, kNaNf).first;
  auto pst = fu.add_property_map<VertexIndex, int>(prop::followup_site, 0).first;
  if (use_external) {
    auto pza = fu.add_property_map<VertexIndex, float>(prop::tex_external_z, kNaNf).first;
    for (VertexIndex v : fu.vertices()) pza[v] = float(za[std::size_t(v)]);
  }
  for (VertexIndex v : fu.vertices()) {
    const std::size_t i = std::size_t(v);
    pzg[v] = float(zg[i]);
    pzt[v] = float(zt[i]);
    pev[v] = ev[i];
    pst[v] = site_of[i];
  }
}

//! Step 6: the marrow regions, and the oedema sites among them (those whose patch shows no geometric change).
//! district_cap (finite): the rerun with the district's noise reference; the bone's own σ stays the one of
//! its first run.
void oedema_sites(FollowupBone& b, const ImageVolume& base_img, const LabelVolume& base_labels,
                  const ImageVolume& fu_img, const FollowupOptions& o,
                  double district_cap = std::numeric_limits<double>::infinity()) {
  const bool rerun = std::isfinite(district_cap);
  Mesh& fu = *b.followup;
  MarrowChangeOptions mo = o.marrow;
  mo.max_sigma = std::max(mo.min_sigma, std::min(mo.max_sigma, district_cap));
  b.oedema_sites.clear();
  const bool fitted = b.intensity_refined && o.intensity.fit_intensity_map;
  mo.followup_scale = fitted ? b.intensity.gain : b.harmonise_scale;
  mo.followup_offset = fitted ? b.intensity.offset : b.harmonise_offset;
  MarrowChangeResult mc =
      marrow_change(*b.baseline, &fu, b.label, b.transform, base_img, base_labels, fu_img, mo);
  b.marrow_regions = std::int64_t(mc.regions.size());
  b.marrow_voxels = mc.interior_voxels;
  b.marrow_sigma = mc.sigma;
  if (!rerun) b.marrow_own_sigma = mc.own_sigma;
  b.marrow_sigma_capped = rerun || mc.sigma < mc.own_sigma;
  b.marrow_peak_threshold_z = mc.peak_threshold_z;
  const auto gz = fu.property_map<VertexIndex, float>(prop::geom_z).first;
  const auto site = fu.property_map<VertexIndex, int>(prop::followup_site).first;
  for (VertexIndex v : fu.vertices()) {
    const int r = mc.vertex_region.empty() ? 0 : mc.vertex_region[std::size_t(v)];
    if (r == 0) continue;
    MarrowRegion& reg = mc.regions[std::size_t(r - 1)];
    if (std::isfinite(gz[v])) reg.max_geom_z = std::max(reg.max_geom_z, std::abs(double(gz[v])));
    if (site[v] > 0) reg.near_erosion = true;
  }
  std::vector<int> new_id(mc.regions.size() + 1, 0);
  for (const MarrowRegion& reg : mc.regions) {
    if (reg.near_erosion || !(reg.max_geom_z < b.site_peak_threshold)) continue;
    b.oedema_sites.push_back(reg);
    b.oedema_sites.back().id = int(b.oedema_sites.size());
    new_id[std::size_t(reg.id)] = b.oedema_sites.back().id;
  }
  auto pm = fu.add_property_map<VertexIndex, float>(prop::marrow_change, kNaNf).first;
  auto po = fu.add_property_map<VertexIndex, int>(prop::oedema_site, 0).first;
  for (VertexIndex v : fu.vertices()) {
    const std::size_t i = std::size_t(v);
    pm[v] = float(mc.vertex_change[i]);
    po[v] = new_id[std::size_t(mc.vertex_region[i])];
  }
}

//! Per follow-up vertex: the extent of a voxel along its normal n, Σ_a |n · axis_a| (the grid's axis vectors,
//! spacing included), the larger of the follow-up grid's (n) and the baseline grid's (R⁻¹ n, R the
//! rotation of baseline → follow-up): how far a surface from either mask can move when one layer of voxels
//! flips. mm. A vertex without a normal (no face) takes the largest extent, the voxel's diagonal.
std::vector<double> voxel_extent_along_normals(const Mesh& fu, const Grid& base, const Grid& followup,
                                               const RigidTransform& t) {
  const std::vector<Vec3> normals = internal::vertex_normals(fu);
  const Mat3 rt = t.rotation.transpose();
  const double diagonal = std::max(base.spacing().norm(), followup.spacing().norm());
  std::vector<double> h(normals.size());
  for (std::size_t i = 0; i < normals.size(); ++i) {
    const Vec3 nf = followup.linear().transpose() * normals[i];
    const Vec3 nb = base.linear().transpose() * (rt * normals[i]);
    h[i] = normals[i].squaredNorm() > 0.5 ? std::max(nf.cwiseAbs().sum(), nb.cwiseAbs().sum()) : diagonal;
  }
  return h;
}

//! The two surfaces' volumes differ by more than the factor 0.7 (an erosion removes a few per cent of a
//! carpal bone; the phantom's deepest sites take < 3 %): the labels most likely name two different bones (a
//! mask of another subject or convention, labels swapped).
bool volumes_mismatch(const SurfaceStats& base, const SurfaceStats& fu) {
  const double vb = base.volume_mm3, vf = fu.volume_mm3;
  if (!(vb > 0.0 && vf > 0.0)) return false;
  const double r = vf / vb;
  return !(r >= 0.7 && r <= 1.0 / 0.7);
}

//! For a failed registration of such a pair: say so, with both volumes. "" otherwise.
std::string volume_mismatch_hint(const SurfaceStats& base, const SurfaceStats& fu) {
  if (!volumes_mismatch(base, fu)) return "";
  const double vb = base.volume_mm3, vf = fu.volume_mm3, r = vf / vb;
  char b[192];
  std::snprintf(
      b, sizeof b,
      "; the bone is %.0f mm^3 at baseline and %.0f mm^3 at follow-up (x%.2f): are the two labels the "
      "same bone?",
      vb, vf, r);
  return b;
}

void analyse_bone(FollowupBone& b, const ImageVolume& base_img, const LabelVolume& base_labels,
                  const ImageVolume& fu_img, const LabelVolume& fu_labels, const FollowupOptions& o,
                  const RigidRegistrationOptions& reg, double h_scale, double h_offset) {
  b.registration = register_rigid(*b.baseline, *b.followup, reg);
  b.transform = b.registration.transform;
  if (!b.registration.ok()) {
    b.status = BoneStatus::Failed;
    b.reason = "registration: " + describe_outcome(b.registration.status, b.registration.reason) +
               volume_mismatch_hint(b.baseline_surface, b.followup_surface);
    return;
  }
  if (o.intensity_refinement) {
    IntensityRefinementOptions io = o.intensity;
    io.followup_scale = h_scale;
    io.followup_offset = h_offset;
    b.intensity = refine_rigid_intensity(base_img, base_labels, fu_img, fu_labels, b.label,
                                         b.registration.transform, io);
    if (b.intensity.ok()) {
      b.transform = b.intensity.transform;
      b.intensity_refined = true;
    }
  }
  const Vec3 c = principal_axes(*b.baseline).centroid_mm;
  b.centroid_shift_mm = (b.transform.apply(c) - c).norm();
  Mesh moved = *b.baseline;
  transform_mesh(moved, b.transform);
  b.hausdorff = hausdorff_distance(moved, *b.followup, o.hausdorff);
  Mesh& fu = *b.followup;
  b.distance = surface_distance(fu, moved, o.distance);
  b.geometry = normalise_distances(fu, o.geometry);

  const std::vector<float> ifu = external_intensity(fu, fu_img, o);
  Mesh back = fu;  // the follow-up surface in the baseline frame: T⁻¹(p)
  transform_mesh(back, b.transform.inverse());
  const std::vector<float> ibase = external_intensity(back, base_img, o);
  b.harmonise_scale = h_scale;
  b.harmonise_offset = h_offset;

  auto ib = fu.add_property_map<VertexIndex, float>(prop::intensity_baseline, kNaNf).first;
  auto iff = fu.add_property_map<VertexIndex, float>(prop::intensity_followup, kNaNf).first;
  auto td = fu.add_property_map<VertexIndex, float>(prop::tex_diff, kNaNf).first;
  auto pr = fu.add_property_map<VertexIndex, float>(prop::followup_product, kNaNf).first;
  const auto gn = fu.property_map<VertexIndex, float>(prop::geom_norm).first;
  std::vector<Mesh::Property_map<VertexIndex, float>> eps;
  for (double e : o.epsilons)
    eps.push_back(fu.add_property_map<VertexIndex, float>(eps_name(e), kNaNf).first);
  std::vector<float> score(fu.number_of_vertices(), kNaNf);
  double sum = 0;
  std::int64_t valid = 0;
  b.max_tex_diff = -std::numeric_limits<double>::infinity();
  for (VertexIndex v : fu.vertices()) {
    const std::size_t i = std::size_t(v);
    const double f = std::clamp(h_scale * double(ifu[i]) + h_offset, 0.0, 1.0), bl = ibase[i];
    ib[v] = ibase[i];
    iff[v] = float(f);
    if (!std::isfinite(f) || !std::isfinite(bl) || !std::isfinite(ifu[i])) {
      ++b.texture_missing;
      continue;
    }
    const double t = std::clamp(bl - f, -1.0, 1.0), g = gn[v];
    td[v] = float(t);
    pr[v] = float(g * t);
    for (std::size_t k = 0; k < eps.size(); ++k) eps[k][v] = float(t + o.epsilons[k] * g);
    score[i] = o.site_score == SiteScore::Epsilon ? float(t + o.site_epsilon * g) : float(g * t);
    sum += t;
    ++valid;
    b.max_tex_diff = std::max(b.max_tex_diff, t);
  }
  b.mean_tex_diff = valid ? sum / double(valid) : std::numeric_limits<double>::quiet_NaN();
  if (!valid) b.max_tex_diff = std::numeric_limits<double>::quiet_NaN();

  // Texture change (the evidence's texture cue), noise-calibrated cues, evidence, sites.
  const std::size_t nv = fu.num_vertices();
  std::vector<double> tex(nv, kNaN), loss(nv, kNaN);
  const auto dist = fu.property_map<VertexIndex, float>(prop::dist_followup_mm).first;
  if (o.texture_change == TextureChange::Profile) {
    TextureChangeOptions to = o.profile;
    const bool fitted = b.intensity_refined && o.intensity.fit_intensity_map;
    to.followup_scale = fitted ? b.intensity.gain : h_scale;
    to.followup_offset = fitted ? b.intensity.offset : h_offset;
    tex = texture_change(fu, b.label, b.transform, base_img, base_labels, fu_img, fu_labels, to).change;
  } else {
    for (VertexIndex v : fu.vertices())
      tex[std::size_t(v)] =
          o.texture_change == TextureChange::Signed ? double(td[v]) : std::abs(double(td[v]));
  }
  auto tc = fu.add_property_map<VertexIndex, float>(prop::tex_change, kNaNf).first;
  for (VertexIndex v : fu.vertices()) {
    const std::size_t i = std::size_t(v);
    tc[v] = float(tex[i]);
    loss[i] = -double(dist[v]);
    b.tex_change_missing += std::isfinite(tex[i]) ? 0 : 1;
  }
  std::vector<double> external;
  if (o.evidence_external_texture && o.texture_change == TextureChange::Profile) {
    external.assign(nv, kNaN);
    for (VertexIndex v : fu.vertices()) external[std::size_t(v)] = std::abs(double(td[v]));
  }
  evidence_and_sites(b, fu, loss, tex, external, score,
                     voxel_extent_along_normals(fu, base_labels.grid, fu_labels.grid, b.transform), o);
  if (o.marrow_change) oedema_sites(b, base_img, base_labels, fu_img, o);
  for (const auto& s : b.sites) b.eroded_volume_mm3 += s.volume_mm3;
  b.eroded_percent =
      b.baseline_surface.volume_mm3 > 0 ? 100.0 * b.eroded_volume_mm3 / b.baseline_surface.volume_mm3 : 0;
  b.ramris_estimate = ramris_step(b.eroded_percent);
  b.status = BoneStatus::Ok;
}

}  // namespace

double loss_evidence(double zg, double zt, double gate_z) {
  if (!std::isfinite(zg)) return kNaN;
  const double t = std::isfinite(zt) ? std::max(0.0, zt) : 0.0;
  const double gate = 0.5 * std::erfc(-(zg - gate_z) / std::sqrt(2.0));  // Φ(zg − gate_z)
  return std::max(0.0, zg) + gate * t;
}

CueNoise robust_noise(const std::vector<double>& values, double min_sigma) {
  std::vector<double> v;
  for (double x : values)
    if (std::isfinite(x)) v.push_back(x);
  if (v.empty()) throw InvalidInput("robust_noise: no finite value");
  CueNoise r;
  r.vertices = std::int64_t(v.size());
  r.median = median(v);
  for (double& x : v) x = std::abs(x - r.median);
  r.sigma = std::max(1.4826 * median(v), min_sigma);
  return r;
}

int ramris_step(double p) {
  if (!(p > 0)) return 0;
  return std::min(10, int(std::ceil(p / 10.0 - 1e-12)));
}

double roc_auc(const std::vector<double>& scores, const std::vector<bool>& truth) {
  if (scores.size() != truth.size()) throw InvalidInput("roc_auc: scores and truth differ in size");
  std::vector<std::pair<double, bool>> v;
  for (std::size_t i = 0; i < scores.size(); ++i)
    if (std::isfinite(scores[i])) v.emplace_back(scores[i], truth[i]);
  std::sort(v.begin(), v.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  double pos = 0, neg = 0, rank_sum = 0;
  for (std::size_t i = 0; i < v.size();) {
    std::size_t j = i;
    while (j < v.size() && v[j].first == v[i].first) ++j;
    const double avg_rank = 0.5 * double(i + 1 + j);  // ranks i+1 … j
    for (std::size_t k = i; k < j; ++k)
      if (v[k].second) rank_sum += avg_rank;
    i = j;
  }
  for (const auto& e : v) (e.second ? pos : neg) += 1;
  if (pos == 0 || neg == 0) throw InvalidInput("roc_auc: needs both positive and negative cases");
  return (rank_sum - pos * (pos + 1) / 2) / (pos * neg);
}

FollowupResult analyse_followup(const ImageVolume& baseline_image, const LabelVolume& baseline_labels,
                                const ImageVolume& followup_image, const LabelVolume& followup_labels,
                                const FollowupOptions& o) {
  if (!baseline_image.grid.same_as(baseline_labels.grid))
    throw InvalidInput("the baseline image and mask are on different grids: " +
                           baseline_image.grid.describe_difference(baseline_labels.grid),
                       "baseline_labels");
  if (!followup_image.grid.same_as(followup_labels.grid))
    throw InvalidInput("the follow-up image and mask are on different grids: " +
                           followup_image.grid.describe_difference(followup_labels.grid),
                       "followup_labels");
  if (!(o.site_threshold > -2 && o.site_threshold < 3))
    throw InvalidOption("must lie in (-2, 3), got " + format_option(o.site_threshold), "site_threshold");
  if (!(o.min_site_area_mm2 >= 0) || !std::isfinite(o.min_site_area_mm2))
    throw InvalidOption("must be finite and >= 0 mm2, got " + format_option(o.min_site_area_mm2),
                        "min_site_area_mm2");
  if (!(o.search_radius_mm > 0) || !std::isfinite(o.search_radius_mm))
    throw InvalidOption("must be finite and > 0 mm, got " + format_option(o.search_radius_mm),
                        "search_radius_mm");
  if (!(o.geometry.cap_mm > 0) || !std::isfinite(o.geometry.cap_mm))
    throw InvalidOption("must be finite and > 0 mm, got " + format_option(o.geometry.cap_mm),
                        "geometry.cap_mm");
  for (double e : o.epsilons)
    if (!std::isfinite(e) || e < 0)
      throw InvalidOption("every epsilon must be finite and >= 0, got " + format_option(e), "epsilons");
  if (!(o.site_noise_quantile >= 0 && o.site_noise_quantile <= 1))
    throw InvalidOption("must lie in [0, 1], got " + format_option(o.site_noise_quantile),
                        "site_noise_quantile");
  if (!(o.site_peak_factor >= 0) || !std::isfinite(o.site_peak_factor))
    throw InvalidOption("must be finite and >= 0, got " + format_option(o.site_peak_factor),
                        "site_peak_factor");
  if (!(o.site_min_depth_voxels >= 0) || !std::isfinite(o.site_min_depth_voxels))
    throw InvalidOption("must be finite and >= 0, got " + format_option(o.site_min_depth_voxels),
                        "site_min_depth_voxels");
  if (!(o.site_extent_fraction >= 0 && o.site_extent_fraction < 1))
    throw InvalidOption("must lie in [0, 1), got " + format_option(o.site_extent_fraction),
                        "site_extent_fraction");
  if (!(o.min_loss_sigma_mm > 0) || !std::isfinite(o.min_loss_sigma_mm))
    throw InvalidOption("must be finite and > 0 mm, got " + format_option(o.min_loss_sigma_mm),
                        "min_loss_sigma_mm");
  if (!(o.min_texture_sigma > 0) || !std::isfinite(o.min_texture_sigma))
    throw InvalidOption("must be finite and > 0, got " + format_option(o.min_texture_sigma),
                        "min_texture_sigma");
  if (!std::isfinite(o.site_evidence)) throw InvalidOption("must be finite", "site_evidence");
  if (!std::isfinite(o.site_min_loss_z)) throw InvalidOption("must be finite", "site_min_loss_z");
  if (!std::isfinite(o.evidence_gate_z)) throw InvalidOption("must be finite", "evidence_gate_z");
  if (!(o.noise_exclusion_mm >= 0))
    throw InvalidOption("must be >= 0 mm, got " + format_option(o.noise_exclusion_mm), "noise_exclusion_mm");
  if (o.marrow_change) check_marrow_change_options(o.marrow);
  if (!(o.marrow_district_factor >= 0) || !std::isfinite(o.marrow_district_factor))
    throw InvalidOption("must be finite and >= 0, got " + format_option(o.marrow_district_factor),
                        "marrow_district_factor");
  require_unit_range(baseline_image, "baseline_image");
  require_unit_range(followup_image, "followup_image");

  FollowupResult r;
  for (double e : o.epsilons) r.epsilon_properties.push_back(eps_name(e));
  const std::vector<int> lb = labels_present(baseline_labels), lf = labels_present(followup_labels);
  const std::set<int> sb(lb.begin(), lb.end()), sf(lf.begin(), lf.end());
  std::vector<int> common;
  for (int l : lb) (sf.count(l) ? common : r.baseline_only).push_back(l);
  for (int l : lf)
    if (!sb.count(l)) r.followup_only.push_back(l);
  if (!o.only.empty()) {
    for (int l : o.only)
      if (!sb.count(l) || !sf.count(l))
        throw InvalidInput("label " + std::to_string(l) + ": not present in the mask",
                           !sb.count(l) ? "baseline_labels" : "followup_labels");
    common = o.only;
    std::sort(common.begin(), common.end());
    common.erase(std::unique(common.begin(), common.end()), common.end());
  }
  if (common.empty()) throw InvalidInput("no label in common with the baseline mask", "followup_labels");

  double scale = 1.0, offset = 0.0;
  if (o.harmonise) {
    const auto [b5, b95] = bone_window_percentiles(baseline_image, baseline_labels);
    const auto [f5, f95] = bone_window_percentiles(followup_image, followup_labels);
    if (f95 > f5) {
      scale = (b95 - b5) / (f95 - f5);
      offset = b5 - scale * f5;
    }
  }
  ExtractSurfacesOptions eo = o.extract;
  eo.labels = common;
  ExtractSurfacesResult sb_, sf_;
  try {
    sb_ = extract_surfaces(baseline_labels, eo);
  } catch (const InvalidInput& e) {
    e.reraise_within("baseline_labels");
  }
  try {
    sf_ = extract_surfaces(followup_labels, eo);
  } catch (const InvalidInput& e) {
    e.reraise_within("followup_labels");
  }
  RigidRegistrationOptions reg = o.registration;
  if (o.district_alignment && common.size() > 1) {
    // Bones whose volumes do not match stay out of the union (when others remain): they would pull it.
    std::vector<std::size_t> in_union;
    for (std::size_t i = 0; i < common.size(); ++i) {
      if (volumes_mismatch(sb_.surfaces[i].stats, sf_.surfaces[i].stats))
        r.district_excluded.push_back(common[i]);
      else
        in_union.push_back(i);
    }
    if (in_union.empty()) {
      r.district_excluded.clear();
      for (std::size_t i = 0; i < common.size(); ++i) in_union.push_back(i);
    }
    Mesh ub, uf;
    for (std::size_t i : in_union) {
      ub += *sb_.surfaces[i].mesh;
      uf += *sf_.surfaces[i].mesh;
    }
    RigidRegistrationOptions d = o.registration;
    d.max_iterations = o.district_iterations;
    d.require_convergence = false;
    d.max_rmse_mm = std::numeric_limits<double>::infinity();  // a start only: the bones move apart
    d.min_inlier_fraction = 0.0;
    r.district = register_rigid(ub, uf, d);
    if (!r.district.ok())
      throw NotConverged("the district-level alignment of the two exams failed: " +
                         describe_outcome(r.district.status, r.district.reason));
    reg.initial_alignment = InitialAlignment::Given;
    reg.initial = r.district.transform;
  }
  for (std::size_t i = 0; i < common.size(); ++i) {
    FollowupBone b;
    b.label = common[i];
    b.baseline = sb_.surfaces[i].mesh;
    b.followup = sf_.surfaces[i].mesh;
    b.baseline_surface = sb_.surfaces[i].stats;
    b.followup_surface = sf_.surfaces[i].stats;
    if (o.on_bone) o.on_bone(b.label, i + 1, common.size());
    try {
      analyse_bone(b, baseline_image, baseline_labels, followup_image, followup_labels, o, reg, scale,
                   offset);
    } catch (const Error& e) {
      b.status = BoneStatus::Failed;
      b.reason = e.what();
    }
    r.bones.push_back(std::move(b));
  }
  if (o.marrow_change && o.marrow_district_factor > 0) {
    // District noise reference (file comment, step 6): bones whose own marrow noise is far above the exam's.
    std::vector<double> s;
    for (const FollowupBone& b : r.bones)
      if (b.status == BoneStatus::Ok && b.marrow_voxels > 0) s.push_back(b.marrow_own_sigma);
    if (s.size() >= 3) {
      const double cap = o.marrow_district_factor * median(s);
      for (FollowupBone& b : r.bones)
        if (b.status == BoneStatus::Ok && b.marrow_voxels > 0 && b.marrow_own_sigma > cap) {
          try {
            oedema_sites(b, baseline_image, baseline_labels, followup_image, o, cap);
          } catch (const Error& e) {
            b.status = BoneStatus::Failed;
            b.reason = e.what();
          }
        }
    }
  }
  return r;
}

}  // namespace osteomap
