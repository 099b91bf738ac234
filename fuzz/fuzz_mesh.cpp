// Mesh readers: one target per format (OSTEOMAP_FUZZ_EXT = ".ply", ".vtk", ".obj", ".off", ".stl"), each
// input read in the strict mode, then in the repair mode with reorientation and property renaming; a mesh
// that is read is also written back to PLY and VTK and read again (what the pipeline does with it).
#include "fuzz_common.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"

#ifndef OSTEOMAP_FUZZ_EXT
#error "define OSTEOMAP_FUZZ_EXT"
#endif

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace io = osteomap::io;
  static const std::string path = osteomap::fuzz::temp_path("mesh", OSTEOMAP_FUZZ_EXT);
  static const std::string out_ply = osteomap::fuzz::temp_path("mesh_out", ".ply");
  static const std::string out_vtk = osteomap::fuzz::temp_path("mesh_out", ".vtk");
  osteomap::fuzz::write_file(path, data, size);
  osteomap::Mesh strict;
  osteomap::fuzz::expect_clean([&] { io::read_mesh(path, strict); });
  io::MeshReadOptions repair;
  repair.topology = io::MeshReadOptions::Topology::Repair;
  repair.inverted = io::MeshReadOptions::Inverted::Reorient;
  repair.rename_reserved_properties = true;
  osteomap::Mesh mesh;
  io::MeshReadReport report;
  bool read = false;
  osteomap::fuzz::expect_clean([&] {
    io::read_mesh(path, mesh, repair, &report);
    read = true;
  });
  if (read) {
    for (const std::string* out : {&out_ply, &out_vtk}) {
      osteomap::fuzz::expect_clean([&] {
        io::write_mesh(*out, mesh);
        osteomap::Mesh back;
        io::read_mesh(*out, back, repair, nullptr);
        if (back.number_of_vertices() != mesh.number_of_vertices())
          std::abort();  // a round trip loses nothing
      });
      std::remove(out->c_str());
    }
  }
  std::remove(path.c_str());
  return 0;
}
