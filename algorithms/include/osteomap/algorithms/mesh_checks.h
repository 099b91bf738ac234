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

}  // namespace osteomap
