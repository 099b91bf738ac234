// Writes the seed corpus of every fuzz target: small valid files of each format and layout (made by
// osteomap's own writers where it has one, by hand otherwise), so that no binary blob is committed.
//   osteomap_fuzz_corpus OUTDIR   →   OUTDIR/<target>/<seed>
#include <CGAL/boost/graph/generators.h>
#include <zlib.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/verse.h"

namespace fs = std::filesystem;
using namespace osteomap;

namespace {

std::string dir;

std::string read_all(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void put(const std::string& target, const std::string& name, const std::string& bytes) {
  fs::create_directories(dir + "/" + target);
  std::ofstream f(dir + "/" + target + "/" + name, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), std::streamsize(bytes.size()));
}

std::string scratch(const std::string& name) {
  return (fs::temp_directory_path() / ("osteomap_corpus_" + name)).string();
}

//! An icosahedron of radius r about c, with one property of each exported type and normals.
Mesh ico(double r, const Vec3& c) {
  Mesh m;
  CGAL::make_icosahedron(m, Point3(c[0], c[1], c[2]), r);
  auto label = m.add_property_map<VertexIndex, std::int32_t>("v:label", 0).first;
  auto hu = m.add_property_map<VertexIndex, float>("v:hu_euclidean", 0.f).first;
  auto d = m.add_property_map<VertexIndex, double>("v:dist_mm", 0.0).first;
  auto fl = m.add_property_map<VertexIndex, std::uint8_t>("v:flags", 0).first;
  auto n = m.add_property_map<VertexIndex, Vector3>(prop::vertex_normal, Vector3(0, 0, 1)).first;
  for (const VertexIndex v : m.vertices()) {
    label[v] = std::int32_t(v.idx()) - 3;
    hu[v] = float(v.idx()) * 1.5f;
    d[v] = 1e-3 * double(v.idx());
    fl[v] = std::uint8_t(v.idx() * 7);
    const Point3& p = m.point(v);
    n[v] = Vector3((p.x() - c[0]) / r, (p.y() - c[1]) / r, (p.z() - c[2]) / r);
  }
  return m;
}

void mesh_seeds(const std::string& target, const Mesh& m, const std::string& ext,
                const std::string& name = "ours") {
  put(target, name + ext, io::mesh_bytes(name + ext, m));
}

std::string gz(const std::string& raw) {
  const std::string p = scratch("gz.gz");
  gzFile f = gzopen(p.c_str(), "wb6");
  gzwrite(f, raw.data(), unsigned(raw.size()));
  gzclose(f);
  std::string out = read_all(p);
  fs::remove(p);
  return out;
}

void nifti_seeds() {
  Mat4 a = Mat4::Identity();
  a.topLeftCorner<3, 3>() << 0.75, -0.1, 0, 0.1, 1.25, 0, 0, 0, 2.5;
  a.topRightCorner<3, 1>() = Vec3(-12.5, 30.25, -8);
  const Grid g({4, 3, 2}, a);
  ImageVolume img(g);
  for (std::size_t i = 0; i < img.data.size(); ++i) img.data[i] = float(i) * 10.5f - 100.0f;
  LabelVolume lab(g);
  for (std::size_t i = 0; i < lab.data.size(); ++i) lab.data[i] = std::int32_t(i % 4);
  struct Item {
    std::string name;
    std::string bytes;
  };
  std::vector<Item> raw;
  auto add_image = [&](const std::string& name, io::NiftiDatatype t) {
    const std::string p = scratch(name + ".nii");
    io::write_image(p, img, t);
    raw.push_back({name, read_all(p)});
    fs::remove(p);
  };
  add_image("float32", io::NiftiDatatype::Float32);
  add_image("int16", io::NiftiDatatype::Int16);
  add_image("float64", io::NiftiDatatype::Float64);
  {
    const std::string p = scratch("labels.nii");
    io::write_labels(p, lab, io::NiftiDatatype::UInt8);
    raw.push_back({"labels_uint8", read_all(p)});
    fs::remove(p);
  }
  {  // NIfTI-2 (a dimension over 32767)
    ImageVolume wide(Grid::axis_aligned({32768, 1, 1}, Vec3(0.5, 1, 1)), 7.0f);
    const std::string p = scratch("wide.nii");
    io::write_image(p, wide, io::NiftiDatatype::UInt8);
    raw.push_back({"nifti2_uint8", read_all(p)});
    fs::remove(p);
  }
  // The same float image with the qform only (sform_code 0, offset 254) and with neither (pixdim).
  std::string q = raw[0].bytes;
  q[254] = q[255] = 0;
  raw.push_back({"qform_only", q});
  std::string none = q;
  none[252] = none[253] = 0;
  raw.push_back({"pixdim_only", none});
  for (const Item& it : raw) {
    put("nifti", it.name + ".nii", it.bytes);
    put("nifti_gz", it.name + "_compress",
        std::string(1, '\0') + it.bytes);  // even first byte: compressed here
    put("nifti_gz", it.name + "_stream", std::string(1, '\1') + gz(it.bytes));  // odd: the .gz file itself
  }
}

void mesh_format_seeds() {
  const Mesh m = ico(2.0, Vec3(0.1, -0.2, 0.3));
  for (const char* t : {"ply", "map"}) mesh_seeds(t, m, ".ply");
  mesh_seeds("vtk", m, ".vtk");
  mesh_seeds("obj", m, ".obj");
  mesh_seeds("off", m, ".off");
  // A mesh that fills most of fuzz_map's 8×8×8 image.
  mesh_seeds("map", ico(3.0, Vec3(0.2, 0.1, 0.0)), ".ply", "inside_the_image");

  // PLY: ASCII with a quad and a pentagon, property types, a Slicer LPS tag; binary big-endian.
  put("ply", "ascii_polygons.ply",
      "ply\nformat ascii 1.0\ncomment SPACE=LPS\nelement vertex 6\nproperty float x\nproperty float y\n"
      "property float z\nproperty uchar red\nproperty short s\nproperty int hu_internal\nelement face 3\n"
      "property list uchar int vertex_indices\nend_header\n"
      "0 0 0 1 -2 5\n1 0 0 2 3 6\n1 1 0 3 4 7\n0 1 0 4 5 8\n0.5 1.5 0 5 6 9\n0.5 0.5 1 6 7 10\n"
      "4 0 1 2 3\n5 0 1 2 4 3\n3 0 1 5\n");
  {
    std::string b =
        "ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
        "property double z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face 4\n"
        "property list uchar uint vertex_indices\nend_header\n";
    auto be = [&](const void* p, std::size_t n) {
      const auto* c = static_cast<const char*>(p);
      for (std::size_t i = n; i-- > 0;) b.push_back(c[i]);
    };
    const double v[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    for (const auto& p : v) {
      for (double x : p) be(&x, 8);
      for (float x : {0.f, 0.f, 1.f}) be(&x, 4);
    }
    const std::uint32_t f[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
    for (const auto& t : f) {
      b.push_back(3);
      for (std::uint32_t x : t) be(&x, 4);
    }
    put("ply", "binary_big_endian.ply", b);
  }
  // VTK: ASCII classic layout with polygons, strips, SCALARS, FIELD, cell data; ASCII 5.1 layout.
  put("vtk", "ascii_classic.vtk",
      "# vtk DataFile Version 3.0\n3D Slicer output. SPACE=RAS\nASCII\nDATASET POLYDATA\nPOINTS 5 float\n"
      "0 0 0 1 0 0 1 1 0 0 1 0 0.5 0.5 1\nPOLYGONS 2 9\n4 0 1 2 3\n3 0 1 4\nTRIANGLE_STRIPS 1 5\n4 1 2 4 3\n"
      "POINT_DATA 5\nSCALARS height double 1\nLOOKUP_TABLE default\n0 0 0 0 1\n"
      "FIELD FieldData 2\nring 1 5 int\n1 2 3 4 5\nvoxel_euclidean 1 5 int\n-1 2 3 4 5\n"
      "NORMALS normals float\n0 0 1 0 0 1 0 0 1 0 0 1 0 0 1\nCELL_DATA 4\nSCALARS area float 1\n"
      "LOOKUP_TABLE default\n1 2 3 4\n");
  put("vtk", "ascii_51.vtk",
      "# vtk DataFile Version 5.1\nvtk output SPACE=LPS\nASCII\nDATASET POLYDATA\nPOINTS 4 float\n"
      "0 0 0 1 0 0 0 1 0 0 0 1\nMETADATA\nINFORMATION 0\n\nPOLYGONS 5 12\nOFFSETS vtktypeint64\n0 3 6 9 12\n"
      "CONNECTIVITY vtktypeint64\n0 2 1 0 1 3 0 3 2 1 2 3\n");
  // OBJ and OFF: polygons, comments, negative references, colours.
  put("obj", "polygons.obj",
      "# 3D Slicer output. SPACE=LPS\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1\nvt 0 0\nvn 0 0 1\n"
      "g part\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -5 -4 -1\nf 2 3 5\nf 3 4 5\nf 4 1 5\n");
  put("off", "polygons.off",
      "COFF\n# comment SPACE=RAS\n5 5 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n"
      "0 1 0 9 9 9 255\n0.5 0.5 1 1 1 1 255\n4 3 2 1 0\n3 0 1 4\n3 1 2 4\n3 2 3 4\n3 3 0 4\n");
  // STL: ASCII and binary tetrahedra.
  const double t[4][3][3] = {{{0, 0, 0}, {0, 1, 0}, {1, 0, 0}},
                             {{0, 0, 0}, {1, 0, 0}, {0, 0, 1}},
                             {{0, 0, 0}, {0, 0, 1}, {0, 1, 0}},
                             {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  std::string ascii = "solid tet SPACE=RAS\n";
  std::string bin(80, ' ');
  std::memcpy(bin.data(), "binary tet SPACE=LPS", 20);
  const std::uint32_t n = 4;
  bin.append(reinterpret_cast<const char*>(&n), 4);
  for (const auto& tri : t) {
    ascii += " facet normal 0 0 0\n  outer loop\n";
    const float zero[3] = {0, 0, 0};
    bin.append(reinterpret_cast<const char*>(zero), 12);
    for (const auto& p : tri) {
      char line[128];
      std::snprintf(line, sizeof line, "   vertex %g %g %g\n", p[0], p[1], p[2]);
      ascii += line;
      const float f[3] = {float(p[0]), float(p[1]), float(p[2])};
      bin.append(reinterpret_cast<const char*>(f), 12);
    }
    ascii += "  endloop\n endfacet\n";
    bin.append(2, '\0');
  }
  put("stl", "ascii.stl", ascii + "endsolid tet\n");
  put("stl", "binary.stl", bin);
}

void verse_seeds() {
  const Grid g = Grid::axis_aligned({40, 50, 60}, Vec3(1, 1, 2));
  const std::string p = scratch("ctd.json");
  io::write_verse_centroids(
      p, g, {{20, {}, g.to_world(Vec3(10.5, 20, 30))}, {21, {}, g.to_world(Vec3(11, 22, 33.25))}});
  put("verse", "ours.json", read_all(p));
  fs::remove(p);
  put("verse", "python_nan.json",
      "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 20, \"X\": NaN, \"Y\": 1, \"Z\": 2}, "
      "{\"label\": 22, \"X\": 1.5, \"Y\": -Infinity, \"Z\": 2}, {\"label\": 23, \"X\": 1e3, \"Y\": 2e-3, "
      "\"Z\": \"nan\"}]");
  put("verse", "old_pir.json",
      "[{\"label\": 20, \"X\": 10, \"Y\": 20, \"Z\": 30}, {\"label\": 24, \"X\": 11, \"Y\": 21, \"Z\": 31}]");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: osteomap_fuzz_corpus OUTDIR\n");
    return 2;
  }
  dir = argv[1];
  nifti_seeds();
  mesh_format_seeds();
  verse_seeds();
  return 0;
}
