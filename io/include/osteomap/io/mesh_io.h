#pragma once
//! \file mesh_io.h
//! \brief Reading and writing triangle meshes (world millimetres, RAS+) with their per-vertex properties.
//!
//! Formats, chosen by extension:
//! - `.ply`: read (ASCII or binary) and written (binary little-endian). Every mesh property named `v:<name>`
//!   of type float, double, int32 or uint8 is written as PLY vertex property `<name>`; `v:normal_out` is
//!   written as nx, ny, nz. On reading, each extra PLY vertex property becomes `v:<name>` again, so values
//!   round-trip. Opens in MeshLab, CloudCompare, Open3D.
//! - `.vtk`: legacy VTK polydata, binary, written with every such property as an array of one
//!   `FIELD FieldData` block under POINT_DATA (so that a default vtkPolyDataReader sees all of them) and
//!   `v:normal_out` as NORMALS; opens in ParaView and 3D Slicer. Read: legacy polydata, ASCII or binary,
//!   SCALARS and FIELD arrays alike.
//! - `.off`, `.obj`, `.stl`: read (geometry only); `.off` and `.obj` also written.
//!
//! Coordinate tag (3D Slicer's convention): every file written says `SPACE=RAS` — in the VTK title line, a
//! PLY `comment SPACE=RAS` line, an OBJ/OFF `#` comment. On reading, the header text (VTK title, PLY
//! comments, OBJ/OFF comments, STL header) is searched for `SPACE=RAS`, then `SPACE=LPS`, as Slicer does; LPS
//! coordinates (and normals) are converted to RAS by negating x and y. A file without a tag is read as
//! MeshReadOptions::untagged says (RAS by default) and the report says it had none; check_lps_mirror then
//! tells whether the mesh would fit the image better mirrored.
//!
//! Polygons of ≥ 4 vertices are triangulated by osteomap itself, robustly for any finite coordinates: the
//! decisions are exact 2D orientation predicates in the polygon's dominant plane; convex polygons are split
//! as CGAL's triangulate_faces splits them, others by ear clipping (up to 4096 vertices for a non-convex
//! polygon); a polygon that cannot be triangulated (zero area, self-intersecting in its plane) is
//! InvalidInput in the strict mode and left out in the repair mode.
#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap::io {

//! The coordinate system a mesh file declares.
enum class CoordinateSpace { Unknown, Ras, Lps };
}  // namespace osteomap::io
namespace osteomap {
template <>
struct EnumNames<io::CoordinateSpace> {
  static constexpr const char* what = "coordinate space";
  static constexpr std::array<EnumName<io::CoordinateSpace>, 3> names{
      {{io::CoordinateSpace::Ras, "RAS"},
       {io::CoordinateSpace::Lps, "LPS"},
       {io::CoordinateSpace::Unknown, "unknown"}}};
};
}  // namespace osteomap
namespace osteomap::io {
using osteomap::to_string;

struct MeshReadOptions {
  enum class Topology {
    //! The faces must form an oriented 2-manifold as they are: a face with a repeated vertex, an edge of
    //! three faces, two faces running along an edge in the same direction, a vertex where several fans meet
    //! are InvalidInput naming the element (STL soups are always merged and oriented).
    Strict,
    //! Such meshes are repaired (the triangle-soup reading the winding-number inside test exists for):
    //! faces with a repeated vertex dropped, orientation made consistent where possible and non-manifold
    //! vertices duplicated (CGAL orient_polygon_soup; a duplicate keeps its original's properties), then
    //! turned outward when the signed volume is negative. A mesh that is a 2-manifold already is unchanged.
    Repair
  };
  Topology topology = Topology::Strict;
  enum class Inverted {
    Refuse,   //!< a closed mesh whose faces point inward (negative enclosed volume) is InvalidInput
    Reorient  //!< ... is turned outward (every face reversed) and the report says so
  };
  Inverted inverted = Inverted::Refuse;
  //! Input vertex properties named like osteomap results (is_reserved_property_name) get an "in_" prefix, so
  //! that results computed later never sit beside a stale column of the same name.
  bool rename_reserved_properties = false;
  //! How to read a file without SPACE tag (Slicer assumes LPS; osteomap's files were RAS before tagging).
  CoordinateSpace untagged = CoordinateSpace::Ras;
};

//! What read_mesh found and did; notes has one line per action, for stderr and the outputs.
struct MeshReadReport {
  CoordinateSpace space_tag = CoordinateSpace::Unknown;  //!< the tag in the file (Unknown: none)
  bool mirrored_from_lps = false;                        //!< x and y were negated
  std::int64_t polygons_triangulated = 0;                //!< faces of ≥ 4 vertices split into triangles
  std::int64_t polygons_removed = 0;  //!< repair: polygons that could not be triangulated, left out
  std::int64_t degenerate_faces_removed =
      0;                                   //!< repair/STL: faces with a repeated vertex (or STL duplicates)
  bool repaired = false;                   //!< repair or STL: the faces were re-oriented / re-connected
  std::int64_t faces_reversed = 0;         //!< repair/STL: faces reversed for a consistent orientation
  std::int64_t vertices_duplicated = 0;    //!< repair/STL: copies made at non-manifold vertices
  std::int64_t non_manifold_edges = 0;     //!< repair/STL: edges of more than two faces found
  std::int64_t non_manifold_vertices = 0;  //!< repair/STL: vertices where several fans meet
  bool reoriented = false;                 //!< every face was reversed (inside-out mesh)
  //! Signed enclosed volume, mm³, after any reorientation (closed or repaired meshes; NaN otherwise).
  double signed_volume_mm3 = std::numeric_limits<double>::quiet_NaN();
  std::vector<std::pair<std::string, std::string>> renamed_properties;  //!< (from, to), "v:" names
  std::vector<std::string> notes;
};

//! Reads a triangle mesh, strict (MeshReadOptions defaults): an inside-out closed mesh is refused.
//! \throw IoError (missing, truncated, corrupt, unknown extension), InvalidInput (no faces, NaN coordinates,
//!        a face that indexes a missing vertex, non-manifold input that cannot form a surface mesh, a polygon
//!        that cannot be triangulated, an inside-out closed mesh).
void read_mesh(const std::string& path, Mesh& mesh);

//! Reads a triangle mesh as the options say; `report` (if not null) receives what was found and done.
//! The mesh is replaced only on success. \throw as above (repair mode: InvalidInput only for what cannot
//! be repaired: NaN coordinates, bad indices, no faces left).
void read_mesh(const std::string& path, Mesh& mesh, const MeshReadOptions& options, MeshReadReport* report);

//! read_mesh on a file's bytes already in memory; `path` (its extension chooses the format) names the file
//! in messages. \throw as read_mesh.
void read_mesh_bytes(const std::string& bytes, const std::string& path, Mesh& mesh,
                     const MeshReadOptions& options = {}, MeshReadReport* report = nullptr);

//! Whether a vertex property name ("v:x" or "x") is one osteomap writes or may write: label, component,
//! region, map_status, geom_norm, tex_diff, normal_out, intensity_baseline, intensity_followup,
//! followup_product, and every name starting with hu_, dist_, voxel_, followup_, match_ or tie_.
bool is_reserved_property_name(const std::string& name);

//! Fraction of the vertices that lie within the image (continuous index in [−½, n − ½] on every axis) as
//! they are, and with x and y negated (the LPS reading of the same file).
struct MirrorCheck {
  double inside_fraction = 0.0;
  double mirrored_inside_fraction = 0.0;
  //! The mesh lies mostly outside the image while its LPS mirror lies mostly inside: warn that the file was
  //! probably written in LPS without a tag.
  bool mirror_fits_better() const { return inside_fraction < 0.5 && mirrored_inside_fraction >= 0.9; }
};
MirrorCheck check_lps_mirror(const Mesh& mesh, const Grid& grid);

//! Writes a mesh atomically (temporary file, then rename), tagged SPACE=RAS.
//! \throw IoError on failure (with the system's reason), and when two vertex properties share a name.
void write_mesh(const std::string& path, const Mesh& mesh);

//! One file to write: the mesh (not owned) and its path.
struct MeshFile {
  std::string path;
  const Mesh* mesh = nullptr;
};
//! write_mesh for every file, several at once (TBB; the bytes of each file as write_mesh writes them): a
//! command writes tens of meshes in two formats. \throw IoError as write_mesh; when several fail, the
//! error of the first in the list.
void write_meshes(const std::vector<MeshFile>& files);

//! The bytes write_mesh writes for a file named `path` (its extension chooses the format).
//! \throw as write_mesh.
std::string mesh_bytes(const std::string& path, const Mesh& mesh);

//! Names (`v:...`) of the vertex properties write_mesh exports for this mesh, in the order it writes them.
//! \throw IoError when two vertex properties share a name.
std::vector<std::string> exported_vertex_properties(const Mesh& mesh);

}  // namespace osteomap::io
