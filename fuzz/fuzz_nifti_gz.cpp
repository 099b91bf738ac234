// NIfTI reader through zlib (.nii.gz). The first input byte chooses: even → the rest is a .nii that is
// gzip-compressed here (so headers and voxels are fuzzed behind a valid stream), odd → the rest is written as
// the .nii.gz file itself (corrupt, truncated or bomb-like gzip streams).
#include <zlib.h>

#include <vector>

#include "fuzz_common.h"
#include "osteomap/io/nifti.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  osteomap::fuzz::limit_memory();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const std::string path = osteomap::fuzz::temp_path("niftigz", ".nii.gz");
  if (data[0] % 2 == 0) {
    gzFile f = gzopen(path.c_str(), "wb1");
    if (!f) std::abort();
    if (size > 1) gzwrite(f, data + 1, unsigned(size - 1));
    gzclose(f);
  } else {
    osteomap::fuzz::write_file(path, data + 1, size - 1);
  }
  osteomap::fuzz::expect_clean([&] { osteomap::io::read_image(path); });
  osteomap::fuzz::expect_clean([&] { osteomap::io::read_labels(path); });
  std::remove(path.c_str());
  return 0;
}
