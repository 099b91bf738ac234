#pragma once
//! \file cases.h
//! \brief Cases of a data set on disk: a VerSe layout or a CSV manifest, and loading one spine case (image,
//! mask, centroids) for analyse_spine_dataset. World millimetres, NIfTI RAS+.
#include <map>
#include <string>
#include <vector>

#include "osteomap/algorithms/spine_dataset.h"
#include "osteomap/core/labels.h"
#include "osteomap/io/reports.h"
#include "osteomap/io/verse.h"

namespace osteomap::io {

//! Every case of a VerSe layout under root: rawdata/sub-*/<prefix>_ct.nii[.gz] with
//! derivatives/sub-*/<prefix>_seg-vert_msk.nii[.gz] and (optional) <prefix>_seg-subreg_ctd.json, in sorted
//! order; subject = <prefix>, out_subdir = <prefix>. A CT without its mask is returned with an empty labels
//! path (its loading fails, naming the CT).
//! \throw InvalidInput when root has no rawdata folder or no CT.
std::vector<SpineCaseFiles> find_verse_cases(const std::string& root);

//! Cases of a CSV manifest with the header `subject,image,labels[,centroids]` (relative paths are relative to
//! the manifest's folder; subject ids unique and usable as folder names; out_subdir = subject).
//! \throw IoError when unreadable; InvalidInput naming the line for a missing column, an empty or duplicate
//!        subject, or a file that does not exist.
std::vector<SpineCaseFiles> read_spine_manifest(const std::string& path);

//! Subject id of a single CT: its file name without the NIfTI extension and a trailing "_ct".
std::string subject_from_image_path(const std::string& image_path);

//! Body centroids (world mm) keyed by the mask's labels: VerSe ids are matched by name when the mask uses
//! another convention (a TotalSegmentator mask with a VerSe centroid file); centroids of vertebrae the
//! convention does not name are left out.
std::map<int, Vec3> centroids_for_mask(const std::vector<VertebraCentroid>& verse_centroids,
                                       LabelConvention mask_convention);

//! Reads one case: image, mask (same grid, checked), and centroids when a file is given.
//! \param assume_direction  axis codes for centroid files without a direction element ("" = refuse them)
//! \throw IoError / InvalidInput naming the file.
SpineCaseData load_spine_case(const SpineCaseFiles& files, LabelConvention convention,
                              const std::string& assume_direction = "");

//! The SpineCase of a file case: its loader reads the files with load_spine_case; errors of the analysis name
//! the mask's path.
SpineCase spine_case(const SpineCaseFiles& files, LabelConvention convention,
                     const std::string& assume_direction = "");

}  // namespace osteomap::io
