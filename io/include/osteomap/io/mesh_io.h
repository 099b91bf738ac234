#pragma once
//! \file mesh_io.h
//! \brief Reading and writing triangle meshes (world millimetres) with their per-vertex properties.
//!
//! Formats, chosen by extension:
//! - `.ply`: read (ASCII or binary) and written (binary little-endian). Every mesh property named `v:<name>`
//!   of type float, double, int32 or uint8 is written as PLY vertex property `<name>`; `v:normal_out` is
//!   written as nx, ny, nz. On reading, each extra PLY vertex property becomes `v:<name>` again, so values
//!   round-trip. Opens in MeshLab, CloudCompare, Open3D.
//! - `.vtk`: legacy VTK polydata, binary, written with every such property as a POINT_DATA array (SCALARS,
//!   and NORMALS for `v:normal_out`); opens in ParaView and 3D Slicer. Read: legacy polydata, ASCII or binary.
//! - `.off`, `.obj`, `.stl`: read (geometry only); `.off` and `.obj` also written.
#include <string>
#include <vector>

#include "osteomap/core/mesh_fwd.h"

namespace osteomap::io {

//! Reads a triangle mesh. Polygons are triangulated; STL soups are merged into a connected mesh.
//! \throw IoError (missing, truncated, corrupt, unknown extension), InvalidInput (no faces, NaN coordinates,
//!        a face that indexes a missing vertex, non-manifold input that cannot form a surface mesh).
void read_mesh(const std::string& path, Mesh& mesh);

//! Writes a mesh atomically (temporary file, then rename). \throw IoError on failure.
void write_mesh(const std::string& path, const Mesh& mesh);

//! Names (`v:...`) of the vertex properties write_mesh exports for this mesh, in the order it writes them.
std::vector<std::string> exported_vertex_properties(const Mesh& mesh);

}  // namespace osteomap::io
