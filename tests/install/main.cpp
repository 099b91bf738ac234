// Consumer of the installed osteomap package: builds a label map in memory, extracts its surface and
// returns 0 only when the mesh is closed (and outward, 2-manifold, free of degenerate faces).
#include <osteomap/algorithms/extract_surfaces.h>
#include <osteomap/algorithms/mesh_checks.h>
#include <osteomap/core/mesh.h>
#include <osteomap/core/volume.h>

#include <cstdint>
#include <exception>
#include <iostream>

int main() {
  using namespace osteomap;
  try {
    // A ball of label 3, 6 mm radius, on a 1 × 1.2 × 1.5 mm grid.
    const Grid grid = Grid::axis_aligned({20, 18, 14}, Vec3(1.0, 1.2, 1.5), Vec3(-10, -10, -10));
    LabelVolume labels(grid);
    for (std::int64_t k = 0; k < grid.nz(); ++k)
      for (std::int64_t j = 0; j < grid.ny(); ++j)
        for (std::int64_t i = 0; i < grid.nx(); ++i)
          if ((grid.to_world(i, j, k) - Vec3(0, 0, 0)).norm() <= 6.0) labels.at(i, j, k) = 3;
    const ExtractSurfacesResult result = extract_surfaces(labels);
    if (result.surfaces.size() != 1 || result.surfaces[0].label != 3) {
      std::cerr << "osteomap_consumer: expected one surface of label 3\n";
      return 1;
    }
    const Mesh& mesh = *result.surfaces[0].mesh;
    const bool closed = CGAL::is_closed(mesh);
    const MeshCheckReport report = check_mesh(mesh);
    std::cout << "osteomap_consumer: label 3: " << mesh.number_of_faces() << " faces, "
              << (closed ? "closed" : "NOT closed") << ", check_mesh: " << report.describe() << "\n";
    return closed && report.valid() ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "osteomap_consumer: " << e.what() << "\n";
    return 1;
  }
}
