// Surfaces of a label mask with the image's grey levels mapped onto them.
#include "osteomap/algorithms/map_surfaces.h"

#include "osteomap/core/errors.h"

namespace osteomap {

MapSurfacesResult map_label_surfaces(const ImageVolume& image, const LabelVolume& labels,
                                     const MapSurfacesOptions& options) {
  if (!image.grid.same_as(labels.grid))
    throw InvalidInput(
        "the image and the mask are on different grids: " + image.grid.describe_difference(labels.grid),
        options.labels_input);
  ExtractSurfacesResult surfaces;
  try {
    surfaces = extract_surfaces(labels, options.extract);
  } catch (const InvalidInput& e) {
    if (options.labels_input.empty()) throw;
    e.reraise_within(options.labels_input);
  }
  MapTextureOptions mo = options.map;
  mo.inside.check_self_intersections = false;  // closed and self-intersection-free by construction
  MapSurfacesResult out;
  out.warnings = surfaces.warnings;
  for (LabelSurface& s : surfaces.surfaces) {
    MappedSurface m;
    m.label = s.label;
    m.mesh = s.mesh;
    m.iso_level = s.iso_level;
    m.stats = s.stats;
    m.warnings = s.warnings;
    if (options.progress)
      options.progress("mapping " + label_stem(s.label, options.convention) + " (" +
                       std::to_string(s.stats.vertices) + " vertices)");
    try {
      m.texture = map_texture(*m.mesh, image, mo);
    } catch (const Error& e) {
      e.reraise_within(label_stem(s.label, options.convention));
    }
    out.surfaces.push_back(std::move(m));
  }
  return out;
}

}  // namespace osteomap
