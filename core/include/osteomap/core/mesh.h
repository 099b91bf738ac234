#pragma once
//! \file mesh.h
//! \brief The mesh type of osteomap: a CGAL::Surface_mesh of Epick points, coordinates in world millimetres
//! (NIfTI RAS+ scanner frame). Per-vertex results live in its property maps, named in property_names.h.
//! This header includes CGAL: keep it out of widely included headers (use mesh_fwd.h there).
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>

#include "osteomap/core/mesh_fwd.h"

namespace osteomap {
using Kernel = CGAL::Epick;
using Point3 = Kernel::Point_3;
using Vector3 = Kernel::Vector_3;
using VertexIndex = Mesh::Vertex_index;
using FaceIndex = Mesh::Face_index;
using HalfedgeIndex = Mesh::Halfedge_index;
}  // namespace osteomap
