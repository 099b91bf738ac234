// VerSe centroid JSON: read against a RAS grid (direction element required) and with an assumed direction.
#include "fuzz_common.h"
#include "osteomap/io/verse.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = osteomap::fuzz::temp_path("verse", ".json");
  static const osteomap::Grid ras = osteomap::Grid::axis_aligned({40, 50, 60}, osteomap::Vec3(1, 1, 2));
  static const osteomap::Grid pir = [] {
    osteomap::Mat4 a = osteomap::Mat4::Zero();  // i → posterior, j → inferior, k → right
    a(1, 0) = -1;
    a(2, 1) = -1;
    a(0, 2) = 1;
    a(3, 3) = 1;
    return osteomap::Grid({40, 50, 60}, a);
  }();
  osteomap::fuzz::write_file(path, data, size);
  osteomap::fuzz::expect_clean([&] { osteomap::io::read_verse_centroids(path, ras); });
  osteomap::fuzz::expect_clean([&] { osteomap::io::read_verse_centroids(path, pir, "PIR"); });
  std::remove(path.c_str());
  return 0;
}
