#include "osteomap/io/phantom_io.h"

#include <filesystem>

#include "internal/provenance_json.h"
#include "internal/report_table.h"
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

//! summary.json of a phantom command: the files written and the run's provenance (its record closed now).
void write_summary(const std::string& dir, const std::string& command, std::vector<std::string> files,
                   RunRecorder& record) {
  record.end_stage();
  files.push_back("summary.json");
  nlohmann::ordered_json s;
  s["command"] = command;
  s["files"] = files;
  s["provenance"] = internal::provenance_json(record.snapshot());
  internal::write_json((fs::path(dir) / "summary.json").string(), s);
}
}  // namespace

void write_spine_phantom(const SpinePhantom& ph, const std::string& out_dir, RunRecorder* record) {
  const std::vector<std::string> names = spine_phantom_files();
  if (record) record->stage("write");
  OutputFolder folder(out_dir);
  const std::string& dir = folder.path();
  auto path = [&](std::size_t i) { return (fs::path(dir) / names.at(i)).string(); };
  write_image(path(0), ph.ct, NiftiDatatype::Int16);
  write_labels(path(1), ph.labels, NiftiDatatype::Int16);
  LabelVolume regions(ph.regions.grid);
  std::copy(ph.regions.data.begin(), ph.regions.data.end(), regions.data.begin());
  write_labels(path(2), regions, NiftiDatatype::UInt8);
  std::vector<VertebraCentroid> centroids;
  for (const PhantomVertebra& v : ph.vertebrae)
    centroids.push_back({v.label, v.body_centroid_voxel, v.body_centroid_mm});
  write_verse_centroids(path(3), ph.ct.grid, centroids);
  write_text(path(4), spine_phantom_truth_json(ph));
  if (record) write_summary(dir, "phantom spine", names, *record);
  folder.commit();
}

void write_wrist_phantom(const WristPhantom& ph, const std::string& out_dir, RunRecorder* record) {
  const std::vector<std::string> names = wrist_phantom_files();
  if (record) record->stage("write");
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
  if (record) write_summary(dir, "phantom wrist", names, *record);
  folder.commit();
}

}  // namespace osteomap::io
