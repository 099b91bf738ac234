#pragma once
//! \file map_surfaces.h
//! \brief The `osteomap map` step on volumes in memory: one closed surface per label of a mask
//! (extract_surfaces), then the image's grey levels mapped onto every surface (map_texture). World mm.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

struct MapSurfacesOptions {
  ExtractSurfacesOptions extract;  //!< surfaces (labels: which; empty = every label present)
  MapTextureOptions map;           //!< criteria, inside test, radius, normal profile
  //! Names bones in error messages ("L3: …"; label_stem). The surfaces of extract_surfaces are closed and
  //! free of self-intersections by construction, so the auto inside test skips that check here.
  LabelConvention convention = LabelConvention::None;
  //! What errors about the mask are about (e.g. its path): extract_surfaces' errors are re-raised within it.
  std::string labels_input;
  //! Called with one line before each bone is mapped ("mapping L3 (12034 vertices)"); may be empty.
  std::function<void(const std::string&)> progress;
};

//! One label's surface with the texture mapped onto it.
struct MappedSurface {
  int label = 0;
  std::shared_ptr<Mesh> mesh;  //!< world mm, with the properties map_texture documents
  double iso_level = 0.5;
  SurfaceStats stats;
  std::vector<std::string>
      warnings;  //!< the surface's (LabelSurface::warnings); the texture's are in texture
  MapTextureResult texture;
};

struct MapSurfacesResult {
  std::vector<MappedSurface> surfaces;  //!< in increasing label order
  std::vector<std::string> warnings;    //!< labels requested but absent (ExtractSurfacesResult::warnings)
};

//! Extracts the surfaces of `labels` and maps `image` onto each (see the file comment).
//! \param image   CT (HU) or MRI on the mask's grid
//! \param labels  label mask
//! \throw InvalidInput when the grids differ or as extract_surfaces (within labels_input); map_texture's
//!        errors within the bone's name ("L3: …"), same type.
MapSurfacesResult map_label_surfaces(const ImageVolume& image, const LabelVolume& labels,
                                     const MapSurfacesOptions& options = {});

}  // namespace osteomap
