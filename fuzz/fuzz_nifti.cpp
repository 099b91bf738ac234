// NIfTI reader, uncompressed: header + voxels as read_image and read_labels see them (.nii).
#include "fuzz_common.h"
#include "osteomap/io/nifti.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  osteomap::fuzz::limit_memory();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = osteomap::fuzz::temp_path("nifti", ".nii");
  osteomap::fuzz::write_file(path, data, size);
  osteomap::io::NiftiInfo info;
  osteomap::fuzz::expect_clean([&] { osteomap::io::read_image(path, &info); });
  osteomap::fuzz::expect_clean([&] { osteomap::io::read_labels(path, &info); });
  std::remove(path.c_str());
  return 0;
}
