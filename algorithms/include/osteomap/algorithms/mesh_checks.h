#pragma once
//! \file mesh_checks.h
//! \brief Validity checks of a surface mesh (CGAL Polygon_mesh_processing): closed, 2-manifold, outward,
//! free of degenerate faces and self-intersections.
#include <cstdint>
#include <string>

#include "osteomap/core/mesh_fwd.h"

namespace osteomap {

struct MeshCheckReport {
  std::int64_t border_edges = 0;
  std::int64_t non_manifold_vertices = 0;
  std::int64_t degenerate_faces = 0;
  bool self_intersecting = false;
  //! False when the self-intersection test was skipped: not asked for, not a triangle mesh, or over the
  //! budget of face pairs sharing a vertex (inside.h, self_intersection_pair_budget).
  bool self_intersections_checked = false;
  bool outward = true;  //!< enclosed signed volume > 0 (only meaningful when closed)
  bool triangle_mesh = true;
  bool closed() const { return border_edges == 0; }
  bool valid() const {
    return triangle_mesh && closed() && non_manifold_vertices == 0 && degenerate_faces == 0 &&
           !self_intersecting && outward;
  }
  //! "14 border edges, 2 non-manifold vertices" or "valid".
  std::string describe() const;
};

struct MeshCheckOptions {
  bool self_intersections = true;  //!< the costliest check (AABB tree); skipped over the pair budget
};

//! Runs every check. Never throws on a bad mesh: the report says what is wrong.
MeshCheckReport check_mesh(const Mesh& mesh, const MeshCheckOptions& options = {});

//! Orientation of each connected component (faces joined across edges) of a mesh: the signed volume of
//! each closed component (Σ of the tetrahedra from the mesh's vertex centroid). On a mesh that is outward
//! as a whole (total signed volume > 0), a closed component of negative volume is a closed cavity (an
//! inner shell, as a hollow label gives) or a part whose faces were inverted: both make internal and
//! external swap there.
struct ComponentOrientation {
  std::int64_t components = 0;      //!< connected components of faces
  std::int64_t closed = 0;          //!< of which without border edges
  std::int64_t inward = 0;          //!< closed components of negative signed volume
  std::int64_t inward_faces = 0;    //!< their faces
  std::int64_t faces = 0;           //!< faces of the mesh
  double signed_volume_mm3 = 0.0;   //!< of the whole mesh (all faces)
  double largest_volume_mm3 = 0.0;  //!< largest |signed volume| of a closed component
};
ComponentOrientation component_orientation(const Mesh& mesh);

}  // namespace osteomap
