#include "osteomap/io/phantom_io.h"

#include <filesystem>

#include "osteomap/io/atomic_file.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/output_folder.h"
#include "osteomap/io/verse.h"

namespace osteomap::io {

namespace fs = std::filesystem;

namespace {
void write_text(const std::string& path, const std::string& text) {
  write_file_atomically(path, [&](std::ostream& os) { os << text; });
}
}  // namespace

void write_spine_phantom(const SpinePhantom& ph, const std::string& out_dir) {
  const std::vector<std::string> names = spine_phantom_files();
  OutputFolder folder(out_dir);
  const std::string& dir = folder.path();
  auto path = [&](std::size_t i) { return (fs::path(dir) / names.at(i)).string(); };
  write_image(path(0), ph.ct, NiftiDatatype::Int16);
  write_labels(path(1), ph.labels, NiftiDatatype::Int16);
  LabelVolume regions(ph.regions.grid);
  std::copy(ph.regions.data.begin(), ph.regions.data.end(), regions.data.begin());
  write_labels(path(2), regions, NiftiDatatype::UInt8);
  std::vector<VertebraCentroid> centroids;
  for (const PhantomVertebra& v : ph.vertebrae) centroids.push_back({v.label, v.body_centroid_voxel, v.body_centroid_mm});
  write_verse_centroids(path(3), ph.ct.grid, centroids);
  write_text(path(4), spine_phantom_truth_json(ph));
  folder.commit();
}

void write_wrist_phantom(const WristPhantom& ph, const std::string& out_dir) {
  const std::vector<std::string> names = wrist_phantom_files();
  OutputFolder folder(out_dir);
  const std::string& dir = folder.path();
  auto path = [&](std::size_t i) { return (fs::path(dir) / names.at(i)).string(); };
  write_image(path(0), ph.baseline_image, NiftiDatatype::Float32);
  write_labels(path(1), ph.baseline_labels, NiftiDatatype::UInt8);
  write_image(path(2), ph.followup_image, NiftiDatatype::Float32);
  write_labels(path(3), ph.followup_labels, NiftiDatatype::UInt8);
  for (int t = 0; t < 2; ++t) {
    const Volume<std::uint8_t>& v = t == 0 ? ph.eroded_truth : ph.healed_truth;
    LabelVolume truth(v.grid);
    std::copy(v.data.begin(), v.data.end(), truth.data.begin());
    write_labels(path(std::size_t(4 + t)), truth, NiftiDatatype::UInt8);
  }
  write_text(path(6), wrist_phantom_truth_json(ph));
  folder.commit();
}

}  // namespace osteomap::io
