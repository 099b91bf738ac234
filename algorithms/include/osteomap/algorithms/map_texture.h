#pragma once
//! \file map_texture.h
//! \brief Grey-level texture mapping: for every mesh vertex, the grey level of a voxel near it, by the
//! Euclidean, internal and external criteria, and along the outward normal.
//!
//! All distances are world millimetres through the image's full affine (anisotropic and oblique grids are
//! respected). For a vertex p:
//! - **euclidean**: the voxel whose centre is nearest to p (or, with `trilinear_euclidean`, the trilinear
//!   interpolation at p);
//! - **internal**: the nearest voxel centre *inside* the surface;
//! - **external**: the nearest voxel centre *outside* the surface;
//! - **internal_deep** / **external_deep** (robust to boundary errors): the nearest voxel centre inside
//!   (outside) the surface *and* at least δ = `deep_offset_mm` from it (unsigned distance to the nearest
//!   face, CGAL AABB tree: SurfaceDistance, inside.h), by the same search as internal/external. Default δ:
//!   one voxel (the largest spacing). Why: a mask whose boundary is off by up to one voxel (a 1-voxel
//!   dilation or erosion, a ±1 voxel bias, random boundary flips) has its surface within one voxel of the
//!   true one, so a voxel at least one voxel inside (outside) the mask's surface is inside (outside) the
//!   true one; internal/external take the voxel right at the boundary, the one the error swaps. The price:
//!   the value comes from about 1.5 voxels deeper, and thin parts (cortex thinner than 2 voxels) have no
//!   voxel that deep within the radius (status bit, NaN);
//! - **normal**: trilinear samples at p + t·n, n the outward unit vertex normal (area-weighted face
//!   normals), t from depth_min_mm to depth_max_mm (t < 0 looks inward); their mean, max, or the value at
//!   one depth.
//! Inside/outside is decided by VoxelClassifier (inside.h): exact scanline parity on closed meshes,
//! generalised winding number otherwise. Ties between equidistant voxels go to the lowest linear index,
//! so the result is the same for any thread count. Euclidean ties (a vertex midway between voxel centres,
//! as every raw marching-cubes vertex is: the nearest centres equidistant within 1e-9 relative) are
//! counted (MapTextureResult::euclidean_tie_rate) and, with `euclidean_ties = Inside`, broken toward a tied
//! voxel inside the surface (then the lowest index among those), so that a tie never flips between inside
//! and outside. A vertex outside the image (beyond half a voxel of its
//! border), or with no suitable voxel within `search_radius_mm`, gets NaN and a status bit.
//!
//! Properties written on the mesh (names in property_names.h), and no others:
//! - `v:map_status` (int, MapStatus bits, 0 = all found), always;
//! - for each requested criterion c, in the order requested: `v:hu_<c>` (float, grey level),
//!   `v:dist_<c>_mm` (float, vertex → voxel centre used, or the mean/max sample depth for normal),
//!   `v:voxel_<c>` (int, linear voxel index i + nx·(j + ny·k), −1 when none);
//! - `v:normal_out` (Vector_3, outward unit normal), with the normal criterion only.
//! Properties already on the mesh are kept, except the `v:hu_<c>`, `v:dist_<c>_mm`, `v:voxel_<c>` of
//! criteria not requested now (left by an earlier call, they would disagree with the new `v:map_status`),
//! which are removed. When map_texture throws, no property has been added, changed or removed.
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "osteomap/algorithms/boundary_offset.h"
#include "osteomap/algorithms/inside.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

enum class MapCriterion { Euclidean, Internal, External, Normal, InternalDeep, ExternalDeep };
template <>
struct EnumNames<MapCriterion> {
  static constexpr const char* what = "mapping criterion";
  static constexpr std::array<EnumName<MapCriterion>, 6> names{
      {{MapCriterion::Euclidean, "euclidean"},
       {MapCriterion::Internal, "internal"},
       {MapCriterion::External, "external"},
       {MapCriterion::Normal, "normal"},
       {MapCriterion::InternalDeep, "internal_deep"},
       {MapCriterion::ExternalDeep, "external_deep"}}};
};
//! Every criterion, in the order of the enum (for option choices and tables).
const std::vector<MapCriterion>& all_criteria();
//! Parses a comma-separated list ("euclidean,internal"). \throw InvalidInput on an unknown or repeated name.
std::vector<MapCriterion> parse_criteria(const std::string& list);
//! Name of the grey-level property a criterion writes (`v:hu_<criterion>`, property_names.h).
const char* hu_property(MapCriterion c);

//! Bits of `v:map_status`.
enum MapStatus : int {
  kMapOk = 0,
  kMapOutsideVolume = 1,    //!< the vertex lies outside the image
  kMapNoEuclidean = 2,      //!< nothing found (euclidean)
  kMapNoInternal = 4,       //!< no inside voxel within the search radius
  kMapNoExternal = 8,       //!< no outside voxel within the search radius
  kMapNormalOutside = 16,   //!< the whole normal profile lies outside the image
  kMapNoInternalDeep = 32,  //!< no inside voxel at least deep_offset_mm deep within the search radius
  kMapNoExternalDeep = 64,  //!< no outside voxel at least deep_offset_mm out within the search radius
};

//! How a euclidean tie (nearest voxel centres equidistant within 1e-9 relative) is broken.
enum class EuclideanTies {
  LowestIndex,  //!< the lowest linear index (osteomap up to this version)
  Inside        //!< a tied voxel inside the surface if there is one (the lowest such index), else as above
};
template <>
struct EnumNames<EuclideanTies> {
  static constexpr const char* what = "euclidean tie rule";
  static constexpr std::array<EnumName<EuclideanTies>, 2> names{
      {{EuclideanTies::LowestIndex, "lowest_index"}, {EuclideanTies::Inside, "inside"}}};
};
EuclideanTies parse_euclidean_ties(const std::string& s);  //!< parse_enum. \throw InvalidOption

struct NormalProfileOptions {
  enum class Reduce { Mean, Max, At };
  double depth_min_mm = 0.0;     //!< first sample depth along the outward normal (negative: inward)
  double depth_max_mm = 2.0;     //!< last sample depth
  double step_mm = 0.25;         //!< sample spacing (the last sample is at depth_max_mm)
  Reduce reduce = Reduce::Mean;  //!< At: the single depth depth_min_mm
};

struct MapTextureOptions {
  std::vector<MapCriterion> criteria{MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External};
  InsideOptions inside;              //!< how inside/outside is decided
  double search_radius_mm = 5.0;     //!< the nearest inside/outside voxel is looked for within this distance
  bool trilinear_euclidean = false;  //!< euclidean = trilinear interpolation at the vertex
  NormalProfileOptions normal;       //!< the normal criterion
  //! δ of internal_deep / external_deep, mm; 0 = one voxel (the largest spacing). Must be < search radius.
  double deep_offset_mm = 0.0;
  EuclideanTies euclidean_ties = EuclideanTies::LowestIndex;  //!< Inside needs the inside test
  double tie_rate_warning = 0.2;  //!< a euclidean tie rate above this is a warning (see warnings)
  //! Check that the surface lies on the image's edge (boundary_offset.h): a mask grown or shrunk by about
  //! a voxel, which swaps what internal and external read, is a warning.
  bool boundary_check = true;
  BoundaryOffsetOptions boundary;  //!< its `parallel` is this struct's
  bool parallel = true;            //!< TBB; false: every step on the calling thread. Same bytes either way
};

//! Statistics of one criterion over the vertices with a value.
struct CriterionStats {
  MapCriterion criterion = MapCriterion::Euclidean;
  std::int64_t valid = 0;                                 //!< vertices with a value
  std::int64_t missing = 0;                               //!< vertices with NaN
  double mean = 0, median = 0, std = 0, p5 = 0, p95 = 0;  //!< grey levels (HU for CT)
};

struct MapTextureResult {
  InsideMethod inside_method = InsideMethod::None;  //!< the method used (None: no criterion needed one)
  std::string inside_reason;                        //!< why (auto)
  std::vector<CriterionStats> stats;                //!< one per requested criterion, in request order
  std::int64_t vertices = 0;
  std::int64_t vertices_outside_volume = 0;
  //! Euclidean ties: vertices whose nearest voxel centres are equidistant (within 1e-9 relative), over the
  //! vertices with a euclidean value; NaN when the euclidean criterion is not requested or trilinear.
  std::int64_t euclidean_ties = 0;
  double euclidean_tie_rate = std::numeric_limits<double>::quiet_NaN();
  double deep_offset_mm = 0.0;  //!< δ used by the deep criteria (0 when none was requested)
  //! Median offset of the image's edge from the surface, voxels (boundary_offset.h; + outside, − inside);
  //! NaN without boundary_check.
  double boundary_offset_vox = std::numeric_limits<double>::quiet_NaN();
  //! What makes the values doubtful, one line each (for stderr and the reports): an inverted mesh (signed
  //! volume < 0) or faces pointing against the others' outward orientation, under the inside test; a
  //! criterion without any value; a euclidean tie rate above tie_rate_warning; the image's edge a voxel or
  //! more off the surface (boundary_check).
  std::vector<std::string> warnings;
};

//! Maps the image onto the mesh's vertices, writing the properties listed above. A mesh with removed
//! elements is garbage-collected first (its vertex indices then change).
//! \pre mesh in world mm (same frame as the image's affine). For internal/external, an outward-oriented
//!      surface (closed for the exact test).
//! \throw InvalidInput (empty mesh or image, NaN vertex, bad options, image of ≥ 2^31 voxels, every vertex
//!        outside the image),
//!        TopologyError (exact inside test on an open mesh).
MapTextureResult map_texture(Mesh& mesh, const ImageVolume& image, const MapTextureOptions& options = {});

//! Moments and percentiles of a sample, NaNs ignored (counted as missing). p5, median, p95: linear
//! interpolation between order statistics (numpy's default, Hyndman–Fan type 7), exact; std: n − 1
//! denominator. All NaN when no value is left.
CriterionStats describe_values(std::vector<double> values);

//! Intensity normalisation to [0, 1] (MRI): min–max, or a percentile window clamped to [0, 1]. The window's
//! ends are the type-7 percentiles of the finite voxels (linear interpolation between order statistics, as
//! describe_values; osteomap up to 63da027 took the nearest order statistic, rank round(p·(n − 1))).
struct NormalizeOptions {
  enum class Method { MinMax, Percentile };
  Method method = Method::Percentile;
  double low_percentile = 1.0;    //!< maps to 0
  double high_percentile = 99.0;  //!< maps to 1
};
//! \throw InvalidInput on a constant image or bad percentiles.
ImageVolume normalize_intensities(const ImageVolume& image, const NormalizeOptions& options = {});

}  // namespace osteomap
