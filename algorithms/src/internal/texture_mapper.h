#pragma once
// The texture mapper behind map_texture (map_texture.h): the set-up of one call (checks, index positions,
// grid geometry, inside classifier and side look-up, the property columns) and one method per stage and per
// search path. map_texture() is TextureMapper(mesh, image, options).run().
//
// Stages, in order (the constructor, then run()); with options.parallel = false every loop is serial:
//   1. constructor: checks, garbage collection, continuous index position of every vertex, grid geometry;
//      refuses a mesh wholly outside the image before anything is written;
//   2. build_side_lookup: the inside classifier and, over the vertices' index box, SideBits (exact) or
//      SideCache (winding); prepare_normal_profile: vertex normals and sample depths (normal criterion);
//   3. add_columns: v:map_status and one (hu, dist, voxel) triple per criterion, stale ones removed;
//   4. search_vertex for every vertex: the nearest voxel (any / inside / outside) — the 3×3×3 cube on
//      orthogonal grids (search_cube_bits with packed sides or without sides, search_cube_offers with the
//      winding cache), then shells of growing half-width until no farther voxel can be nearer or tied
//      (search_shells, any grid) — and the normal profile;
//   5. gather: the grey levels of the voxels found;
//   6. statistics per criterion, the euclidean tie rate and the warnings; 7. write_normals (v:normal_out,
//      normal criterion).
// The deep criteria (internal_deep, external_deep) have their own search (search_deep: shells of growing
// half-width, candidates tested nearest first), so that the default criteria's fast paths are unchanged.
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "internal/voxel_sides.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/mesh.h"

namespace osteomap::internal {

//! Nearest candidate so far. Squared distances within a relative 1e-10 count as equal (exact ties, such as a
//! vertex midway between voxel centres, come out of the affine with rounding noise) and then the lower linear
//! index wins, so the choice does not depend on how the distance was rounded.
struct Best {
  double d2 = std::numeric_limits<double>::infinity();
  std::int64_t lin = -1;
  void offer(double d, std::int64_t l) {
    if (lin < 0) {
      d2 = d;
      lin = l;
      return;
    }
    const double tol = 1e-10 * std::max(d, d2);
    if (d < d2 - tol || (d <= d2 + tol && l < lin)) {
      d2 = d;
      lin = l;
    }
  }
};

//! Per-vertex results of one criterion, written straight into its properties (float grey level and
//! distance, int voxel index); null pointers when the criterion is not requested.
struct Column {
  float* hu = nullptr;
  float* dist = nullptr;
  int* voxel = nullptr;
  void clear(std::size_t v) const {  // nothing found (yet)
    if (!hu) return;
    hu[v] = dist[v] = std::numeric_limits<float>::quiet_NaN();
    voxel[v] = -1;
  }
};

//! The search state of one vertex: its continuous index u, the voxel c nearest to it, and the best
//! candidate so far of each nearest-voxel criterion (done: settled).
struct VertexSearch {
  Vec3 u;
  Index3 c;
  Vec3 d0;  // L·(c − u): world offset of voxel c from the vertex
  Best any, inside, outside;
  bool done_any = true, done_inside = true, done_outside = true;
  bool tie = false;  // the euclidean nearest is tied (within kTie relative, texture_mapper.cpp)
};

struct Cube;       // the 3×3×3 cube around c on an orthogonal grid (texture_mapper.cpp)
struct CubeSides;  // the packed sides of that cube and its listed neighbours (texture_mapper.cpp)

class TextureMapper {
 public:
  //! Stage 1. \throw InvalidInput as map_texture.
  TextureMapper(Mesh& mesh, const ImageVolume& image, const MapTextureOptions& options);
  TextureMapper(const TextureMapper&) = delete;
  TextureMapper& operator=(const TextureMapper&) = delete;
  ~TextureMapper();

  //! Stages 2–7. Call once. \throw TopologyError (exact inside test on an open mesh).
  MapTextureResult run();

 private:
  bool has(MapCriterion c) const;
  Vec3 point(std::size_t v) const;
  // Stages.
  void check_inputs() const;
  void index_positions();
  void build_side_lookup();
  void add_columns();
  void search_vertex(std::size_t v);
  void gather();
  void statistics();
  void write_normals();
  // The nearest-voxel search of one vertex.
  void search_nearest(VertexSearch& s) const;
  void search_cube_bits(VertexSearch& s) const;
  void search_cube_offers(VertexSearch& s) const;
  void search_shells(VertexSearch& s, std::int64_t r0) const;
  Best nearest_in_cube(Cube& cube, CubeSides& sides, unsigned want) const;
  double bound2(const VertexSearch& s, std::int64_t r) const;
  void update_done(VertexSearch& s, std::int64_t r) const;
  VoxelSide side_at(std::int64_t i, std::int64_t j, std::int64_t k) const;
  void store(const Column& col, const Best& b, int missing_bit, std::size_t v) const;
  void prepare_normal_profile();
  void normal_profile(std::size_t v);
  // Euclidean ties and the deep criteria.
  void euclidean_tie(VertexSearch& s) const;
  Best search_deep(const VertexSearch& s, VoxelSide want) const;
  void warnings();
  Column& column(MapCriterion c);

  Mesh& mesh_;
  const ImageVolume& image_;
  const Grid& grid_;
  const MapTextureOptions& o_;
  std::size_t nv_ = 0;
  // Grid geometry.
  Mat3 L_;
  Vec3 L0_, L1_, L2_, spacing_;
  double smin_ = 0;          // smallest singular value of L: mm per index step, at least
  bool orthogonal_ = false;  // the grid's axes are orthogonal (the separable fast paths)
  std::int64_t rmax_ = 0;    // half-width of the largest cube the search radius can need
  double r2max_ = 0;         // search radius², mm²
  // What is searched.
  bool want_euclidean_ = false, search_euclidean_ = false, want_inside_ = false, want_outside_ = false;
  bool want_deep_in_ = false, want_deep_out_ = false, ties_inside_ = false;
  double deep_ = 0;  // δ of the deep criteria, mm
  // Set-up.
  std::vector<Vec3> U_;  // continuous voxel index of every vertex
  std::unique_ptr<VoxelClassifier> classifier_;
  std::unique_ptr<SideCache> side_cache_;              // winding: computed on first use
  std::unique_ptr<SideBits> side_bits_;                // exact: the whole box, two bits per voxel
  std::unique_ptr<SurfaceDistance> surface_distance_;  // deep criteria
  std::vector<std::uint8_t> tie_;                      // per vertex: the euclidean nearest is tied
  std::vector<Vec3> normals_;                          // outward unit vertex normals (normal criterion)
  std::vector<double> depths_;                         // the normal profile's sample depths, mm
  // Outputs.
  int* status_ = nullptr;
  Column col_euclidean_, col_internal_, col_external_, col_normal_, col_internal_deep_, col_external_deep_;
  MapTextureResult result_;
};

}  // namespace osteomap::internal
