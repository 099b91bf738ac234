// map_texture.h: the criterion names, the one-shot map_texture over TextureMapper
// (internal/texture_mapper.h), describe_values and normalize_intensities.
#include "osteomap/algorithms/map_texture.h"

#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "internal/texture_mapper.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/property_names.h"
#include "osteomap/core/statistics.h"

namespace osteomap {

const std::vector<MapCriterion>& all_criteria() {
  static const std::vector<MapCriterion> all = enum_values<MapCriterion>();
  return all;
}

EuclideanTies parse_euclidean_ties(const std::string& s) {
  return parse_enum<EuclideanTies>(s);
}

const char* hu_property(MapCriterion c) {
  switch (c) {
    case MapCriterion::Euclidean:
      return prop::hu_euclidean;
    case MapCriterion::Internal:
      return prop::hu_internal;
    case MapCriterion::External:
      return prop::hu_external;
    case MapCriterion::Normal:
      return prop::hu_normal;
    case MapCriterion::InternalDeep:
      return prop::hu_internal_deep;
    case MapCriterion::ExternalDeep:
      return prop::hu_external_deep;
  }
  return "";
}

std::vector<MapCriterion> parse_criteria(const std::string& list) {
  std::vector<MapCriterion> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const auto end = std::min(list.find(',', start), list.size());
    const std::string w = list.substr(start, end - start);
    out.push_back(parse_enum<MapCriterion>(w));
    if (std::find(out.begin(), out.end() - 1, out.back()) != out.end() - 1)
      throw InvalidInput("mapping criterion '" + w + "' is listed twice");
    start = end + 1;
  }
  return out;
}

MapTextureResult map_texture(Mesh& mesh, const ImageVolume& image, const MapTextureOptions& options) {
  if (options.parallel) return internal::TextureMapper(mesh, image, options).run();
  // Serial: every step on the calling thread, the inside classifier's loops included.
  tbb::task_arena serial(1);
  return serial.execute([&] { return internal::TextureMapper(mesh, image, options).run(); });
}

CriterionStats describe_values(std::vector<double> values) {
  CriterionStats s;
  const auto total = values.size();
  values.erase(std::remove_if(values.begin(), values.end(), [](double x) { return std::isnan(x); }),
               values.end());
  s.valid = std::int64_t(values.size());
  s.missing = std::int64_t(total - values.size());
  if (values.empty()) {
    s.mean = s.median = s.std = s.p5 = s.p95 = std::numeric_limits<double>::quiet_NaN();
    return s;
  }
  double sum = 0;
  for (double x : values) sum += x;  // in vertex order: deterministic
  s.mean = sum / double(values.size());
  double ss = 0;
  for (double x : values) ss += (x - s.mean) * (x - s.mean);
  s.std = values.size() > 1 ? std::sqrt(ss / double(values.size() - 1)) : 0.0;
  const auto q = quantiles_in_place(values, {0.05, 0.5, 0.95});
  s.p5 = q[0];
  s.median = q[1];
  s.p95 = q[2];
  return s;
}

ImageVolume normalize_intensities(const ImageVolume& image, const NormalizeOptions& o) {
  std::vector<float> v;
  v.reserve(image.data.size());
  for (float x : image.data)
    if (std::isfinite(x)) v.push_back(x);
  if (v.empty()) throw InvalidInput("image has no finite voxel");
  double lo, hi;
  if (o.method == NormalizeOptions::Method::MinMax) {
    const auto [a, b] = std::minmax_element(v.begin(), v.end());
    lo = *a;
    hi = *b;
  } else {
    if (!(o.low_percentile >= 0 && o.high_percentile <= 100 && o.low_percentile < o.high_percentile))
      throw InvalidInput("percentile window must satisfy 0 ≤ low < high ≤ 100");
    const auto q = quantiles_in_place(v, {o.low_percentile / 100.0, o.high_percentile / 100.0});
    lo = q[0];
    hi = q[1];
  }
  if (!(hi > lo)) throw InvalidInput("image intensities are constant over the normalisation window");
  ImageVolume out(image.grid);
  for (std::size_t t = 0; t < image.data.size(); ++t)
    out.data[t] = float(std::clamp((double(image.data[t]) - lo) / (hi - lo), 0.0, 1.0));
  return out;
}

}  // namespace osteomap
