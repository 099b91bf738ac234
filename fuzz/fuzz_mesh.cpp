// Mesh readers: one target per format (OSTEOMAP_FUZZ_EXT = ".ply", ".vtk", ".obj", ".off", ".stl"), each
// input read from memory in the strict mode, then in the repair mode with reorientation and property
// renaming; a mesh that is read is also written back to PLY and VTK bytes and read again (what the pipeline
// does with it): nothing may be lost.
#include "fuzz_common.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"

#ifndef OSTEOMAP_FUZZ_EXT
#error "define OSTEOMAP_FUZZ_EXT"
#endif

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace io = osteomap::io;
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  const std::string name = std::string("fuzz") + OSTEOMAP_FUZZ_EXT;
  osteomap::Mesh strict;
  osteomap::fuzz::expect_clean([&] { io::read_mesh_bytes(bytes, name, strict); });
  io::MeshReadOptions repair;
  repair.topology = io::MeshReadOptions::Topology::Repair;
  repair.inverted = io::MeshReadOptions::Inverted::Reorient;
  repair.rename_reserved_properties = true;
  osteomap::Mesh mesh;
  io::MeshReadReport report;
  bool read = false;
  osteomap::fuzz::expect_clean([&] {
    io::read_mesh_bytes(bytes, name, mesh, repair, &report);
    read = true;
  });
  if (!read) return 0;
  for (const char* out : {"back.ply", "back.vtk"}) {
    osteomap::fuzz::expect_clean([&] {
      const std::string written = io::mesh_bytes(out, mesh);
      osteomap::Mesh back;
      io::read_mesh_bytes(written, out, back, repair, nullptr);
      if (back.number_of_vertices() != mesh.number_of_vertices() ||
          back.number_of_faces() != mesh.number_of_faces()) {
        std::fprintf(stderr, "osteomap fuzz: %s round trip lost elements\n", out);
        std::abort();
      }
    });
  }
  return 0;
}
