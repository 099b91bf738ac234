// Is a label volume a mask of the chosen convention, and which bones does the field of view cut?
#include "osteomap/algorithms/label_checks.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <set>

#include "osteomap/algorithms/extract_surfaces.h"  // labels_present
#include "osteomap/core/errors.h"

namespace osteomap {

namespace {

std::string list_labels(const std::vector<int>& l, std::size_t most = 12) {
  std::string s;
  for (std::size_t i = 0; i < l.size() && i < most; ++i) s += (i ? ", " : "") + std::to_string(l[i]);
  if (l.size() > most) s += ", … (" + std::to_string(l.size()) + " in all)";
  return s;
}

std::string list_conventions(const std::vector<LabelConvention>& c) {
  std::string s;
  for (std::size_t i = 0; i < c.size(); ++i)
    s += std::string(i == 0 ? "" : i + 1 == c.size() ? " or " : ", ") + "--convention " + to_string(c[i]);
  return s;
}

}  // namespace

void LabelBox::add_run(std::int64_t i0, std::int64_t i1, std::int64_t j, std::int64_t k) {
  const std::int64_t n = i1 - i0;
  lo = {std::min(lo[0], i0), std::min(lo[1], j), std::min(lo[2], k)};
  hi = {std::max(hi[0], i1 - 1), std::max(hi[1], j), std::max(hi[2], k)};
  voxels += n;
  index_sum[0] += (i0 + i1 - 1) * n / 2;
  index_sum[1] += j * n;
  index_sum[2] += k * n;
}

void LabelBox::merge(const LabelBox& o) {
  for (std::size_t d = 0; d < 3; ++d) {
    lo[d] = std::min(lo[d], o.lo[d]);
    hi[d] = std::max(hi[d], o.hi[d]);
    index_sum[d] += o.index_sum[d];
  }
  voxels += o.voxels;
}

std::map<int, LabelBox> label_boxes(const LabelVolume& v) {
  const auto nx = v.grid.nx(), ny = v.grid.ny(), nz = v.grid.nz();
  tbb::enumerable_thread_specific<std::map<int, LabelBox>> local;
  tbb::parallel_for(tbb::blocked_range<std::int64_t>(0, nz), [&](const tbb::blocked_range<std::int64_t>& r) {
    auto& boxes = local.local();
    for (std::int64_t k = r.begin(); k < r.end(); ++k)
      for (std::int64_t j = 0; j < ny; ++j) {
        const std::int32_t* row = &v.data[std::size_t(v.grid.linear_index(0, j, k))];
        std::int64_t i = 0;
        while (i < nx) {
          while (i + 8 <= nx && (row[i] | row[i + 1] | row[i + 2] | row[i + 3] | row[i + 4] | row[i + 5] |
                                 row[i + 6] | row[i + 7]) == 0)
            i += 8;
          if (i == nx) break;
          const std::int32_t l = row[i];
          if (l == 0) {
            ++i;
            continue;
          }
          std::int64_t e = i + 1;
          while (e < nx && row[e] == l) ++e;
          boxes[l].add_run(i, e, j, k);
          i = e;
        }
      }
  });
  // Integer sums and min/max: the merge order does not change the result.
  std::map<int, LabelBox> all;
  for (const auto& boxes : local)
    for (const auto& [l, b] : boxes) all[l].merge(b);
  return all;
}

LabelBox label_box(const LabelVolume& labels, int label) {
  const auto boxes = label_boxes(labels);
  const auto it = boxes.find(label);
  return it == boxes.end() ? LabelBox{} : it->second;
}

void require_label_map(const LabelVolume& labels, const LabelMapLimits& limits) {
  std::set<std::int32_t> distinct;
  std::int64_t negative = 0;
  std::int32_t lo = 0, last = 0;  // a mask is runs of one label: the set sees each run once
  for (std::int32_t v : labels.data) {
    if (v == 0) continue;
    if (v < 0) ++negative, lo = std::min(lo, v);
    if (v != last && distinct.size() <= std::size_t(limits.max_labels)) distinct.insert(v);
    last = v;
  }
  const bool too_many = distinct.size() > std::size_t(limits.max_labels);
  if (!negative && !too_many) return;
  std::string what = too_many ? "holds more than " + std::to_string(limits.max_labels) + " distinct values"
                              : "holds " + std::to_string(distinct.size()) + " distinct values";
  if (negative)
    what += std::string(too_many ? ", " : ", ") + std::to_string(negative) + " voxels negative (min " +
            std::to_string(lo) + ")";
  throw InvalidInput(what + ": is this an image rather than a label mask?");
}

std::map<int, std::vector<std::string>> labels_at_border(const LabelVolume& labels) {
  std::map<int, std::vector<std::string>> out;
  const auto& d = labels.grid.dims();
  static const char* const kAxis[3] = {"i", "j", "k"};
  for (int a = 0; a < 3; ++a)
    for (int side = 0; side < 2; ++side) {
      if (side == 1 && d[a] == 1) continue;  // one slice: both faces are the same
      const std::int64_t fixed = side ? d[a] - 1 : 0;
      const int b = (a + 1) % 3, c = (a + 2) % 3;
      std::set<int> seen;
      for (std::int64_t u = 0; u < d[b]; ++u)
        for (std::int64_t w = 0; w < d[c]; ++w) {
          std::int64_t idx[3];
          idx[a] = fixed, idx[b] = u, idx[c] = w;
          const int l = labels.at(idx[0], idx[1], idx[2]);
          if (l != 0) seen.insert(l);
        }
      for (int l : seen) out[l].push_back(std::string(kAxis[a]) + (side ? "=max" : "=0"));
    }
  return out;
}

std::string join_border_axes(const std::vector<std::string>& axes) {
  std::string s;
  for (const auto& a : axes) s += (s.empty() ? "" : ", ") + a;
  return s;
}

namespace {

//! Every label of `present` has a name under c, and one is a vertebra (or, when `merged` counts, c's
//! merged-vertebrae label).
bool names_fit(const std::vector<int>& present, LabelConvention c, bool merged) {
  bool all_named = !present.empty(), any_vertebra = false;
  for (int l : present) {
    all_named = all_named && label_name(l, c).has_value();
    any_vertebra = any_vertebra || is_vertebra(l, c) || (merged && is_merged_vertebrae(l, c));
  }
  return all_named && any_vertebra;
}

}  // namespace

std::vector<LabelConvention> spine_conventions_that_fit(const std::vector<int>& present) {
  std::vector<LabelConvention> out;
  for (const auto& n : EnumNames<LabelConvention>::names)
    if (n.value != LabelConvention::None && names_fit(present, n.value, false)) out.push_back(n.value);
  return out;
}

namespace {

enum class NameProblem { None, Merged, Unnamed, NoVertebra };

//! What is wrong with the names of `present` under `convention`, and the message without its hint.
NameProblem name_problem(const std::vector<int>& present, LabelConvention convention, std::string& msg) {
  const std::string conv = std::string("--convention ") + to_string(convention);
  for (int l : present)
    if (is_merged_vertebrae(l, convention)) {
      msg = "label " + std::to_string(l) + " holds every vertebra as one label under " + conv +
            ": a per-vertebra analysis needs a mask with one label per vertebral level (VerSe or "
            "TotalSegmentator `total` ids)";
      return NameProblem::Merged;
    }
  if (convention == LabelConvention::None) return NameProblem::None;  // labels taken as they are
  std::vector<int> unnamed;
  bool any_vertebra = false;
  for (int l : present) {
    if (!label_name(l, convention)) unnamed.push_back(l);
    any_vertebra = any_vertebra || is_vertebra(l, convention);
  }
  if (!unnamed.empty()) {
    msg = "labels " + list_labels(unnamed) + " are not labels of " + conv;
    return NameProblem::Unnamed;
  }
  if (!any_vertebra) {
    msg = "the mask holds no vertebra label under " + conv;
    return NameProblem::NoVertebra;
  }
  return NameProblem::None;
}

std::string fit_hint(const std::vector<LabelConvention>& fit) {
  return fit.empty() ? " (no convention osteomap knows names every label)"
                     : " (the labels fit " + list_conventions(fit) + ")";
}

std::vector<int> present_of(const std::map<int, LabelBox>& boxes) {
  std::vector<int> present;
  for (const auto& [l, b] : boxes)
    if (b.voxels > 0) present.push_back(l);
  return present;
}

std::vector<int> vertebrae_of(const std::vector<int>& present, LabelConvention convention) {
  std::vector<int> v;
  for (int l : present)
    if (is_vertebra(l, convention)) v.push_back(l);
  return v;
}

}  // namespace

void require_spine_convention(const std::vector<int>& present, LabelConvention convention) {
  std::string msg;
  const NameProblem p = name_problem(present, convention, msg);
  if (p == NameProblem::None) return;
  throw InvalidInput(p == NameProblem::Merged ? msg : msg + fit_hint(spine_conventions_that_fit(present)));
}

std::vector<LabelConvention> spine_conventions_that_fit(const std::map<int, LabelBox>& boxes,
                                                        const Grid& grid, double min_step_mm) {
  const std::vector<int> present = present_of(boxes);
  std::vector<LabelConvention> out;
  for (const auto& n : EnumNames<LabelConvention>::names) {
    if (n.value == LabelConvention::None || !names_fit(present, n.value, true)) continue;
    try {
      const std::vector<int> v = vertebrae_of(present, n.value);
      require_vertebra_order(boxes, grid, v, n.value, min_step_mm);
      require_one_vertebra_per_label(boxes, grid, v, n.value);
    } catch (const InvalidInput&) {
      continue;
    }
    out.push_back(n.value);
  }
  return out;
}

void require_spine_mask(const std::map<int, LabelBox>& boxes, const Grid& grid, LabelConvention convention,
                        double min_step_mm) {
  const std::vector<int> present = present_of(boxes);
  // The other conventions that fit the mask: computed only for a message (each runs the order check).
  auto others = [&] {
    std::vector<LabelConvention> fit = spine_conventions_that_fit(boxes, grid, min_step_mm);
    fit.erase(std::remove(fit.begin(), fit.end(), convention), fit.end());
    return fit;
  };
  std::string msg;
  const NameProblem p = name_problem(present, convention, msg);
  if (p == NameProblem::Merged) {
    const auto fit = others();
    throw InvalidInput(fit.empty() ? msg : msg + fit_hint(fit));
  }
  if (p != NameProblem::None) throw InvalidInput(msg + fit_hint(others()));
  try {
    const std::vector<int> v = vertebrae_of(present, convention);
    require_vertebra_order(boxes, grid, v, convention, min_step_mm);
    require_one_vertebra_per_label(boxes, grid, v, convention);
  } catch (const InvalidInput& e) {
    const auto fit = others();
    if (fit.empty()) throw;
    throw InvalidInput(std::string(e.what()) + fit_hint(fit));
  }
}

void require_one_vertebra_per_label(const std::map<int, LabelBox>& boxes, const Grid& grid,
                                    const std::vector<int>& vertebrae, LabelConvention convention,
                                    double max_height_mm) {
  for (int l : vertebrae) {
    const auto it = boxes.find(l);
    if (it == boxes.end() || it->second.voxels == 0) continue;
    const LabelBox& b = it->second;
    double z_lo = std::numeric_limits<double>::infinity(), z_hi = -z_lo;
    for (int c = 0; c < 8; ++c) {
      Vec3 corner;
      for (int a = 0; a < 3; ++a) corner[a] = (c >> a & 1) ? double(b.hi[a]) + 0.5 : double(b.lo[a]) - 0.5;
      const double z = grid.to_world(corner).z();
      z_lo = std::min(z_lo, z);
      z_hi = std::max(z_hi, z);
    }
    if (z_hi - z_lo <= max_height_mm) continue;
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  " spans %.0f mm from foot to head (its box; one vertebra spans under %.0f mm)", z_hi - z_lo,
                  max_height_mm);
    throw InvalidInput("label " + std::to_string(l) + " (" + label_stem(l, convention) + ")" + buf +
                       ": it holds several vertebrae, and a per-vertebra analysis needs one label per level");
  }
}

void require_vertebra_order(const LabelVolume& labels, const std::vector<int>& vertebrae,
                            LabelConvention convention, double min_step_mm) {
  if (vertebrae.size() < 2) return;
  require_vertebra_order(label_boxes(labels), labels.grid, vertebrae, convention, min_step_mm);
}

void require_vertebra_order(const std::map<int, LabelBox>& boxes, const Grid& grid,
                            const std::vector<int>& vertebrae, LabelConvention convention,
                            double min_step_mm) {
  if (vertebrae.size() < 2) return;
  std::map<int, std::pair<Vec3, std::int64_t>> sum;
  for (int l : vertebrae) {
    const auto it = boxes.find(l);
    sum[l] = it == boxes.end()
                 ? std::make_pair(Vec3::Zero(), std::int64_t(0))
                 : std::make_pair(Vec3(double(it->second.index_sum[0]), double(it->second.index_sum[1]),
                                       double(it->second.index_sum[2])),
                                  it->second.voxels);
  }
  std::vector<std::pair<double, int>> by_level;
  for (int l : vertebrae) by_level.emplace_back(spine_level(l, convention), l);
  std::sort(by_level.begin(), by_level.end());
  auto height = [&](int l) {
    const auto& s = sum.at(l);
    const Vec3 c = s.first / double(std::max<std::int64_t>(s.second, 1));
    return grid.to_world(c).z();
  };
  for (std::size_t n = 0; n + 1 < by_level.size(); ++n) {
    const int a = by_level[n].second, b = by_level[n + 1].second;
    if (!sum.at(a).second || !sum.at(b).second) continue;
    const double za = height(a), zb = height(b);
    if (za - zb >= min_step_mm) continue;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.1f and %.1f", za, zb);
    throw InvalidInput(
        "labels " + std::to_string(a) + " (" + label_stem(a, convention) + ") and " + std::to_string(b) +
        " (" + label_stem(b, convention) + ") are not in cranio-caudal order " +
        "(centroid heights z = " + buf + " mm, the first must lie >= " + std::to_string(int(min_step_mm)) +
        " mm above): the mask does not hold vertebrae of " + "--convention " + to_string(convention));
  }
}

}  // namespace osteomap
