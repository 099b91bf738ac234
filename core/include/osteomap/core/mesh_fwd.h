#pragma once
//! \file mesh_fwd.h
//! \brief Forward declaration of osteomap::Mesh, for headers that only pass meshes by reference or pointer.
//! Include <osteomap/core/mesh.h> (which pulls in CGAL) where the full type is needed.
namespace CGAL {
class Epick;
template <class R>
class Point_3;
template <class P>
class Surface_mesh;
}  // namespace CGAL

namespace osteomap {
//! Triangle mesh in world millimetres (CGAL::Surface_mesh over Epick points).
using Mesh = CGAL::Surface_mesh<CGAL::Point_3<CGAL::Epick>>;
}  // namespace osteomap
