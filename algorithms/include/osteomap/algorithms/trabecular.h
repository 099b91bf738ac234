#pragma once
//! \file trabecular.h
//! \brief Trabecular (cancellous) density of a vertebral body: grey-level statistics of a region of interest
//! inside the body, away from its cortex and its endplates, as read in CT osteoporosis screening.
//!
//! All positions and lengths are world millimetres; grey levels are the image's (HU for CT, raw intensity for
//! MRI: the statistics are named neutrally). ROI:
//! 1. the body region of the canal method (vertebra_regions.h: the thick part of the vertebra in front of its
//!    canal, with its rims); when the canal cannot be found, the thick body alone (status ThickBodyOnly);
//! 2. resampled (nearest voxel) on the vertebra's frame-aligned grid (axes e_lr, e_ap, e_si);
//! 3. eroded by an ellipsoid of semi-axes cortex_margin_mm across (e_lr, e_ap) and endplate_margin_mm along
//!    e_si: a cell is in the ROI when its distance to the nearest cell outside the body, with distances along
//!    e_si scaled by cortex_margin_mm / endplate_margin_mm, is at least cortex_margin_mm plus half a cell
//!    (the body's boundary lies half a cell beyond its last cell). So the ROI keeps ≥ 3 mm from the body's
//!    walls (the cortical shell, about 1 mm, and its partial volume) and ≥ 5 mm from the endplates by
//!    default;
//! 4. the voxels of the image whose centre carries the label, whose nearest analysis cell is body and which
//!    fall in an ROI cell.
//! Statistics over those voxels: mean, median (linear interpolation between order statistics), standard
//! deviation (n − 1), 5th and 95th percentiles; their number and volume (count × voxel volume).
//! Published screening thresholds for L1 in CT (about ≤ 110 HU likely osteoporosis, ≥ 160 HU likely normal)
//! refer to such a cancellous ROI.
#include <array>
#include <cstdint>
#include <string>

#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/enum_names.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! How the trabecular ROI was made (first = success).
enum class TrabecularStatus { Ok, ThickBodyOnly, NoFrame, TooSmall };
template <>
struct EnumNames<TrabecularStatus> {
  static constexpr const char* what = "trabecular status";
  static constexpr std::array<EnumName<TrabecularStatus>, 4> names{{
      {TrabecularStatus::Ok, "ok", "ROI in the body region of the canal method"},
      {TrabecularStatus::ThickBodyOnly, "thick_body_only",
       "no canal found: ROI in the thick part of the vertebra at the centroid (posterior limit not checked)"},
      {TrabecularStatus::NoFrame, "no_frame",
       "no anterior-posterior axis (centroid at the centre of mass): no ROI"},
      {TrabecularStatus::TooSmall, "too_small",
       "the eroded body holds fewer voxels than min_voxels: no statistics"},
  }};
};
const char* reason(TrabecularStatus s);  //!< enum_reason: the one-line reason of the table
//! parse_enum. \throw InvalidOption on a name that is not in the table.
TrabecularStatus parse_trabecular_status(const std::string& name);

struct TrabecularOptions {
  double cortex_margin_mm = 3.0;    //!< > 0: distance kept from the body's walls
  double endplate_margin_mm = 5.0;  //!< > 0: distance kept from the endplates (along e_si)
  std::int64_t min_voxels = 8;      //!< ≥ 1: fewer ROI voxels → TooSmall (statistics NaN)
  VertebraRegionsOptions regions;   //!< the canal method that gives the body
};

struct TrabecularResult {
  TrabecularStatus status = TrabecularStatus::Ok;
  std::int64_t voxels = 0;                                          //!< image voxels in the ROI
  double volume_mm3 = 0.0;                                          //!< voxels × voxel volume
  double mean = 0.0, median = 0.0, std = 0.0, p5 = 0.0, p95 = 0.0;  //!< grey levels; NaN without statistics
  Vec3 roi_centre_mm = Vec3::Zero();  //!< centroid of the ROI voxels (world mm; NaN when empty)
  double body_volume_mm3 = 0.0;       //!< label voxels of the body region × voxel volume
  VertebraRegionsStatus regions_status = VertebraRegionsStatus::Ok;  //!< of the canal method
};

//! Trabecular density of one vertebra's body (see the file comment).
//! \param image        CT (HU) or MRI on the mask's grid
//! \param labels       vertebra mask
//! \param centroid_mm  body centroid, world mm
//! \throw InvalidInput when the grids differ, the label is absent, the centroid is not finite, or an option
//!        is out of range. An ROI that cannot be made is a status.
TrabecularResult trabecular_density(const ImageVolume& image, const LabelVolume& labels, int label,
                                    const Vec3& centroid_mm, const TrabecularOptions& options = {});

}  // namespace osteomap
