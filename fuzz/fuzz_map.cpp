// read_mesh (PLY, repair mode) + map_texture on a tiny 8×8×8 image with every criterion, under the auto,
// exact and winding inside tests: the path a foreign mesh takes through `osteomap map --mesh`.
#include "fuzz_common.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace io = osteomap::io;
  using namespace osteomap;
  static const ImageVolume image = [] {
    ImageVolume v(Grid::axis_aligned({8, 8, 8}, Vec3(1.0, 1.0, 1.5), Vec3(-3.5, -3.5, -5.25)));
    for (std::size_t i = 0; i < v.data.size(); ++i) v.data[i] = float(int(i * 37 % 101) - 50);
    return v;
  }();
  io::MeshReadOptions repair;
  repair.topology = io::MeshReadOptions::Topology::Repair;
  repair.inverted = io::MeshReadOptions::Inverted::Reorient;
  repair.rename_reserved_properties = true;
  Mesh mesh;
  bool read = false;
  fuzz::expect_clean([&] {
    io::read_mesh_bytes(std::string(reinterpret_cast<const char*>(data), size), "fuzz.ply", mesh, repair,
                        nullptr);
    read = true;
  });
  if (!read || mesh.number_of_faces() > 20000) return 0;  // keep an execution short
  for (const InsideMethod method : {InsideMethod::Auto, InsideMethod::Exact, InsideMethod::Winding}) {
    Mesh m = mesh;
    MapTextureOptions o;
    o.criteria = {MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External,
                  MapCriterion::Normal};
    o.inside.method = method;
    o.search_radius_mm = 4.0;
    fuzz::expect_clean([&] { map_texture(m, image, o); });
  }
  return 0;
}
