// Data-set cases on disk: VerSe layouts, CSV manifests, loading a spine case.
#include "osteomap/io/cases.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>

#include "internal/concurrent.h"
#include "internal/csv.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/verse.h"

namespace osteomap::io {

namespace fs = std::filesystem;

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

//! The file at base + one of the NIfTI extensions, or "".
std::string find_nifti(const fs::path& base) {
  for (const char* ext : {".nii.gz", ".nii"}) {
    const fs::path p = base.string() + ext;
    if (fs::is_regular_file(p)) return p.string();
  }
  return {};
}

using internal::safe_subject;

}  // namespace

std::vector<SpineCaseFiles> find_verse_cases(const std::string& root) {
  const fs::path raw = fs::path(root) / "rawdata";
  if (!fs::is_directory(raw)) throw InvalidInput("not a VerSe layout (no rawdata folder)", root);
  std::vector<SpineCaseFiles> out;
  std::vector<fs::path> subjects;
  for (const auto& e : fs::directory_iterator(raw))
    if (e.is_directory() && e.path().filename().string().rfind("sub-", 0) == 0) subjects.push_back(e.path());
  std::sort(subjects.begin(), subjects.end());
  for (const auto& sub : subjects) {
    std::vector<fs::path> cts;
    for (const auto& e : fs::directory_iterator(sub)) {
      const std::string n = e.path().filename().string();
      if (e.is_regular_file() && (ends_with(n, "_ct.nii.gz") || ends_with(n, "_ct.nii")))
        cts.push_back(e.path());
    }
    std::sort(cts.begin(), cts.end());
    for (const auto& ct : cts) {
      const std::string n = ct.filename().string();
      const std::string prefix = n.substr(0, n.rfind("_ct.nii"));
      const fs::path deriv = fs::path(root) / "derivatives" / sub.filename();
      if (!safe_subject(prefix) || prefix.find("..") != std::string::npos)
        throw InvalidInput("CT name gives the subject id '" + prefix + "', which is not a plain folder name",
                           ct.string());
      for (const auto& other : out)
        if (other.subject == prefix)
          throw InvalidInput("two CTs give the subject id '" + prefix + "' (also " + other.image +
                                 "): their outputs would collide",
                             ct.string());
      SpineCaseFiles c;
      c.subject = prefix;
      c.image = ct.string();
      c.labels = find_nifti(deriv / (prefix + "_seg-vert_msk"));
      const fs::path ctd = deriv / (prefix + "_seg-subreg_ctd.json");
      if (fs::is_regular_file(ctd)) c.centroids = ctd.string();
      c.out_subdir = prefix;
      out.push_back(c);
    }
  }
  if (out.empty()) throw InvalidInput("no rawdata/sub-*/*_ct.nii.gz found", root);
  return out;
}

std::vector<SpineCaseFiles> read_spine_manifest(const std::string& path) {
  std::vector<SpineCaseFiles> out;
  for (const internal::ManifestRow& r : internal::read_manifest(
           path, {"subject", "image", "labels"}, {"centroids", "reference"},
           "empty manifest (expected a header subject,image,labels[,centroids][,reference])",
           "the header must name the columns subject, image and labels (and optionally centroids, reference)",
           "the manifest lists no case")) {
    SpineCaseFiles f;
    f.subject = r.subject;
    f.image = r.cell.at("image");
    f.labels = r.cell.at("labels");
    if (const auto it = r.cell.find("centroids"); it != r.cell.end()) f.centroids = it->second;
    if (const auto it = r.cell.find("reference"); it != r.cell.end()) f.reference = it->second;
    for (const std::string* p : {&f.image, &f.labels})
      if (p->empty() || !fs::is_regular_file(*p)) throw InvalidInput("no such file '" + *p + "'", r.where);
    for (const std::string* p : {&f.centroids, &f.reference})
      if (!p->empty() && !fs::is_regular_file(*p)) throw InvalidInput("no such file '" + *p + "'", r.where);
    f.out_subdir = f.subject;
    out.push_back(f);
  }
  return out;
}

std::string subject_from_image_path(const std::string& image_path) {
  std::string n = fs::path(image_path).filename().string();
  for (const char* ext : {".nii.gz", ".nii"})
    if (n.size() > std::string(ext).size() && ends_with(n, ext))
      n = n.substr(0, n.size() - std::string(ext).size());
  if (n.size() > 3 && ends_with(n, "_ct")) n = n.substr(0, n.size() - 3);
  return n;
}

std::map<int, Vec3> centroids_for_mask(const std::vector<VertebraCentroid>& ctd, LabelConvention conv) {
  std::map<int, Vec3> out;
  std::map<std::string, int> mask_label_by_name;
  for (int l = 0; l <= 200; ++l)
    if (auto n = label_name(l, conv); n && is_vertebra(l, conv)) mask_label_by_name[*n] = l;
  for (const auto& e : ctd) {
    int label = e.label;
    if (conv != LabelConvention::Verse) {
      const auto n = label_name(e.label, LabelConvention::Verse);
      const auto it = n ? mask_label_by_name.find(*n) : mask_label_by_name.end();
      if (it == mask_label_by_name.end()) continue;
      label = it->second;
    }
    out[label] = e.world_mm;
  }
  return out;
}

SpineCaseData load_spine_case(const SpineCaseFiles& c, LabelConvention convention,
                              const std::string& direction) {
  if (c.labels.empty()) throw InvalidInput("no vertebra mask found for this CT", c.image);
  SpineCaseData d;
  internal::run_both([&] { d.image = read_image(c.image); }, [&] { d.labels = read_labels(c.labels); });
  require_same_grid(d.image.grid, c.image, d.labels.grid, c.labels);
  if (!c.centroids.empty())
    d.centroids_mm =
        centroids_for_mask(read_verse_centroids(c.centroids, d.labels.grid, direction), convention);
  if (!c.reference.empty()) {
    auto reference = std::make_shared<LabelVolume>(read_labels(c.reference));
    require_same_grid(reference->grid, c.reference, d.labels.grid, c.labels);
    d.reference = std::move(reference);
  }
  return d;
}

SpineCase spine_case(const SpineCaseFiles& files, LabelConvention convention,
                     const std::string& assume_direction) {
  SpineCase c;
  c.subject = files.subject;
  c.labels_input = files.labels;
  c.load = [files, convention, assume_direction] {
    return load_spine_case(files, convention, assume_direction);
  };
  return c;
}

}  // namespace osteomap::io
