// End-to-end: a DICOM series folder as --image and a TotalSegmentator folder of per-class masks as --labels,
// on the real data of ../shared/data: the same outputs as from the NIfTI files they correspond to.
#include <filesystem>
#include <set>
#include <string>

#include "cli_support.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/volume.h"
#include "osteomap/io/nifti.h"

using Catch::Matchers::Contains;
using osteomap::test::TempDir;
using namespace osteomap::test;
namespace fs = std::filesystem;

TEST_CASE("cli dicom: map --image DICOM_DIR gives the texture of the dcm2niix NIfTI",
          "[cli][dicom][realdata]") {
  const std::string dir = shared_file("totalsegmentator/example_ct_dicom");
  const std::string nii = shared_file("totalsegmentator/example_ct_dicom_converted.nii.gz");
  const std::string seg = shared_file("totalsegmentator/example_seg_dicom.nii.gz");
  if (dir.empty() || nii.empty() || seg.empty()) return;
  TempDir d("cli_dicom");
  const std::string args =
      "--quiet map --labels " + q(seg) + " --convention totalseg --only 32 --format ply ";
  const Run a = run(d, args + "--image " + q(dir) + " --out " + q(d.str("dicom")));
  INFO(a.err);
  REQUIRE(a.rc == 0);
  const Run b = run(d, args + "--image " + q(nii) + " --out " + q(d.str("nifti")));
  REQUIRE(b.rc == 0);
  CHECK(read_text(d.path() / "dicom" / "texture.csv") == read_text(d.path() / "nifti" / "texture.csv"));
  CHECK(read_text(d.path() / "dicom" / "T12.ply") == read_text(d.path() / "nifti" / "T12.ply"));
  const Csv csv = read_csv(d.path() / "dicom" / "texture.csv");
  REQUIRE_FALSE(csv.rows.empty());
  CHECK(csv.rows[0].at("bone") == "T12");
}

TEST_CASE("cli dicom: mesh --labels TOTALSEG_DIR names the classes without --convention",
          "[cli][dicom][realdata]") {
  const std::string seg = shared_file("totalsegmentator/example_seg.nii.gz");
  if (seg.empty()) return;
  TempDir d("cli_labels_dir");
  const osteomap::LabelVolume labels = osteomap::io::read_labels(seg);
  fs::create_directories(d.path() / "ts" / "segmentations");
  for (int l : {5, 52}) {  // liver, aorta
    osteomap::LabelVolume m(labels.grid, 0);
    for (std::size_t v = 0; v < labels.data.size(); ++v) m.data[v] = labels.data[v] == l;
    osteomap::io::write_labels(
        (d.path() / "ts" / "segmentations" /
         (*osteomap::totalseg_class_name(l, osteomap::LabelConvention::TotalSeg) + ".nii.gz"))
            .string(),
        m, osteomap::io::NiftiDatatype::UInt8);
  }
  const Run r = run(d, "--quiet mesh --labels " + q(d.str("ts")) + " --format ply --out " + q(d.str("out")));
  INFO(r.err);
  REQUIRE(r.rc == 0);
  const auto files = listing(d.path() / "out");
  CHECK(files.count("liver.ply"));
  CHECK(files.count("aorta.ply"));
  CHECK_FALSE(files.count("label_5.ply"));
  const Csv csv = read_csv(d.path() / "out" / "meshes.csv");
  REQUIRE(csv.rows.size() == 2);
  CHECK(csv.rows[0].at("label") == "5");
  CHECK(csv.rows[0].at("name") == "liver");
  CHECK(csv.rows[1].at("name") == "aorta");
}

TEST_CASE("cli dicom: a folder without DICOM as --image exits 2 with one line", "[cli][dicom]") {
  TempDir d("cli_dicom_bad");
  fs::create_directories(d.path() / "empty");
  write_text(d.path() / "labels.nii.gz", "never read: the image is refused first");
  const Run r = run(d, "map --image " + q(d.str("empty")) + " --labels " + q(d.str("labels.nii.gz")) +
                           " --out " + q(d.str("out")));
  CHECK(r.rc == 2);
  CHECK_THAT(r.err, Contains("empty folder"));
  CHECK_FALSE(fs::exists(d.path() / "out"));
}
