// TotalSegmentator folders of per-class masks (io/label_folder.h): a folder made here from a real multilabel
// file reads back as that file, with TotalSegmentator's ids and names; total_mr is told from its class names;
// overlaps, differing grids, non-mask files and unknown names are refused or reported.
#include <cstdint>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/volume.h"
#include "osteomap/io/label_folder.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using Catch::Matchers::Contains;
using osteomap::Grid;
using osteomap::InvalidInput;
using osteomap::IoError;
using osteomap::LabelConvention;
using osteomap::LabelVolume;
using osteomap::Vec3;
using osteomap::test::TempDir;
namespace io = osteomap::io;
namespace fs = std::filesystem;

namespace {

//! The binary mask of one label.
LabelVolume mask_of(const LabelVolume& labels, int label) {
  LabelVolume m(labels.grid, 0);
  for (std::size_t v = 0; v < labels.data.size(); ++v) m.data[v] = labels.data[v] == label ? 1 : 0;
  return m;
}

//! One <class>.nii.gz per label present (names from TotalSegmentator's class table), as TotalSegmentator
//! writes.
std::set<int> split_into_folder(const LabelVolume& labels, const fs::path& dir, LabelConvention task) {
  fs::create_directories(dir);
  std::set<int> present(labels.data.begin(), labels.data.end());
  present.erase(0);
  for (int l : present) {
    const auto name = osteomap::totalseg_class_name(l, task);
    REQUIRE(name);
    io::write_labels((dir / (*name + ".nii.gz")).string(), mask_of(labels, l), io::NiftiDatatype::UInt8);
  }
  return present;
}

LabelVolume small_volume(const Grid& g, const std::vector<std::int64_t>& set_voxels) {
  LabelVolume m(g, 0);
  for (auto v : set_voxels) m.data[std::size_t(v)] = 1;
  return m;
}

}  // namespace

TEST_CASE("label folder: the class tables name every total and total_mr class", "[label_folder]") {
  // The two ends of TotalSegmentator v2's class_map (map_to_binary.py) and the non-bone names of issue 12.
  CHECK(osteomap::label_stem(5, LabelConvention::TotalSeg) == "liver");
  CHECK(osteomap::label_stem(52, LabelConvention::TotalSeg) == "aorta");
  CHECK(osteomap::label_stem(117, LabelConvention::TotalSeg) == "costal_cartilages");
  CHECK(osteomap::label_stem(23, LabelConvention::TotalMr) == "aorta");
  CHECK(osteomap::label_stem(50, LabelConvention::TotalMr) == "brain");
  int total = 0, mr = 0;
  std::set<std::string> names;
  for (int l = 1; l <= 200; ++l) {
    if (auto n = osteomap::totalseg_class_name(l, LabelConvention::TotalSeg)) {
      ++total;
      names.insert(*n);
      CHECK(osteomap::totalseg_class_id(*n, LabelConvention::TotalSeg) == l);
    }
    if (auto n = osteomap::totalseg_class_name(l, LabelConvention::TotalMr)) {
      ++mr;
      CHECK(osteomap::totalseg_class_id(*n, LabelConvention::TotalMr) == l);
    }
  }
  CHECK(total == 117);
  CHECK(names.size() == 117);
  CHECK(mr == 50);
  CHECK(*osteomap::totalseg_class_name(31, LabelConvention::TotalSeg) == "vertebrae_L1");
  CHECK(*osteomap::totalseg_class_name(26, LabelConvention::TotalSeg) == "vertebrae_S1");
  CHECK(osteomap::label_stem(31, LabelConvention::TotalSeg) == "L1");
  CHECK_FALSE(osteomap::totalseg_class_id("L1", LabelConvention::TotalSeg));
  CHECK_FALSE(osteomap::totalseg_class_name(5, LabelConvention::Verse));
}

TEST_CASE("label folder: a folder split from example_seg reads back as the multilabel file",
          "[label_folder][realdata]") {
  const std::string seg = osteomap::test::shared_file("totalsegmentator/example_seg.nii.gz");
  if (seg.empty()) return;
  const LabelVolume labels = io::read_labels(seg);
  TempDir t("label_folder");
  SECTION("TotalSegmentator's layout: DIR/segmentations/<class>.nii.gz, with its other files beside") {
    const auto present =
        split_into_folder(labels, t.path() / "out" / "segmentations", LabelConvention::TotalSeg);
    // Empty masks of absent classes, as TotalSegmentator writes all 117, and a statistics file.
    io::write_labels(t.str("out/segmentations/brain.nii.gz"), LabelVolume(labels.grid, 0),
                     io::NiftiDatatype::UInt8);
    std::ofstream(t.path() / "out" / "segmentations" / "statistics.json") << "{}";
    io::LabelFolderInfo info;
    const LabelVolume back = io::read_label_folder(t.str("out"), &info);
    CHECK(back.grid.same_as(labels.grid, 0.0));
    CHECK(back.data == labels.data);
    CHECK(info.task == LabelConvention::TotalSeg);
    CHECK(info.files.size() == present.size() + 1);
    CHECK(info.ignored_files == 1);
    CHECK(info.overlapping_voxels == 0);
    CHECK(info.warnings.empty());
    CHECK(present.count(5));
    CHECK(present.count(52));
    CHECK(osteomap::label_stem(5, info.task) == "liver");
    CHECK(osteomap::label_stem(52, info.task) == "aorta");
    // read_labels dispatches the folder.
    CHECK(io::read_labels(t.str("out")).data == labels.data);
  }
  SECTION("the masks directly in DIR") {
    split_into_folder(labels, t.path() / "flat", LabelConvention::TotalSeg);
    CHECK(io::read_label_folder(t.str("flat")).data == labels.data);
  }
}

TEST_CASE("label folder: total_mr is told from its class names", "[label_folder][realdata]") {
  const std::string seg = osteomap::test::shared_file("totalsegmentator/example_seg_mr.nii.gz");
  if (seg.empty()) return;
  const LabelVolume labels = io::read_labels(seg);
  TempDir t("label_folder_mr");
  split_into_folder(labels, t.path() / "mr", LabelConvention::TotalMr);
  io::LabelFolderInfo info;
  const LabelVolume back = io::read_label_folder(t.str("mr"), &info);
  CHECK(info.task == LabelConvention::TotalMr);
  CHECK(back.data == labels.data);
  CHECK(info.files.at(19).find("vertebrae.nii.gz") != std::string::npos);
}

TEST_CASE("label folder: overlaps go to the lower id and are reported; bad folders are refused",
          "[label_folder]") {
  TempDir t("label_folder_bad");
  const Grid g = Grid::axis_aligned({4, 3, 2}, Vec3(1, 1, 2), Vec3(-5, 3, 7));
  auto write = [&](const std::string& rel, const LabelVolume& v) {
    fs::create_directories((t.path() / rel).parent_path());
    io::write_labels(t.str(rel), v, io::NiftiDatatype::UInt8);
  };
  auto refuse = [&](const std::string& dir, const std::string& what) {
    try {
      io::read_label_folder(dir);
      FAIL("read " << dir);
    } catch (const osteomap::Error& e) {
      CHECK_THAT(e.what(), Contains(what));
    }
  };
  SECTION("overlap") {
    write("ov/liver.nii.gz", small_volume(g, {0, 1, 2, 3}));    // 5
    write("ov/aorta.nii.gz", small_volume(g, {2, 3, 4}));       // 52
    write("ov/vertebrae_L1.nii.gz", small_volume(g, {3, 23}));  // 31
    io::LabelFolderInfo info;
    const LabelVolume v = io::read_label_folder(t.str("ov"), &info);
    const std::vector<std::int32_t> expect = {5, 5, 5, 5, 52, 0, 0, 0, 0, 0, 0, 0,
                                              0, 0, 0, 0, 0,  0, 0, 0, 0, 0, 0, 31};
    CHECK(v.data == expect);
    // Voxel 2 is in 2 masks (counts 1), voxel 3 in 3 (counts 2); each is met by the lowest id first.
    CHECK(info.overlapping_voxels == 3);
    REQUIRE(info.warnings.size() == 2);
    CHECK_THAT(info.warnings[0],
               Contains("1 voxels are in both liver and vertebrae_L1: given to liver (label 5"));
    CHECK_THAT(info.warnings[1], Contains("2 voxels are in both liver and aorta: given to liver (label 5"));
  }
  SECTION("differing grids") {
    write("grids/liver.nii.gz", small_volume(g, {0}));
    write("grids/spleen.nii.gz",
          small_volume(Grid::axis_aligned({4, 3, 2}, Vec3(1, 1, 2), Vec3(-5, 3, 9)), {0}));
    refuse(t.str("grids"), "liver.nii.gz: not on the grid of");
  }
  SECTION("a file that is not a binary mask") {
    write("nonmask/spleen.nii.gz", small_volume(g, {0}));
    LabelVolume multi(g, 0);
    multi.data[5] = 7;
    write("nonmask/liver.nii.gz", multi);
    refuse(t.str("nonmask"), "liver.nii.gz: not a binary mask: value 7 at voxel (1, 1, 0)");
  }
  SECTION("a file not named after a class") {
    write("names/liver.nii.gz", small_volume(g, {0}));
    write("names/ct.nii.gz", small_volume(g, {0}));
    refuse(t.str("names"), "ct.nii.gz: not named after a class of TotalSegmentator's total or total_mr task");
  }
  SECTION("classes of both tasks") {
    write("both/vertebrae_L1.nii.gz", small_volume(g, {0}));
    write("both/vertebrae.nii.gz", small_volume(g, {1}));
    refuse(t.str("both"), "mixes classes of the total task (vertebrae_L1) and of total_mr (vertebrae)");
  }
  SECTION("no mask at all") {
    fs::create_directories(t.path() / "none");
    std::ofstream(t.path() / "none" / "notes.txt") << "x";
    CHECK_THROWS_AS(io::read_label_folder(t.str("none")), IoError);
  }
}

TEST_CASE("label folder: a DICOM file or folder as labels is refused (DICOM-SEG is not read)",
          "[label_folder]") {
  const std::string dir = osteomap::test::shared_file("totalsegmentator/example_ct_dicom");
  if (dir.empty()) return;
  try {
    io::read_labels(dir);
    FAIL("read a DICOM folder as labels");
  } catch (const InvalidInput& e) {
    CHECK_THAT(e.what(), Contains("DICOM-SEG is not read"));
  }
  std::string file;
  for (const auto& e : fs::directory_iterator(dir)) file = e.path().string();
  try {
    io::read_labels(file);
    FAIL("read a DICOM file as labels");
  } catch (const InvalidInput& e) {
    CHECK_THAT(e.what(), Contains(file + ": a DICOM file given as a label mask: DICOM-SEG is not read"));
  }
}
