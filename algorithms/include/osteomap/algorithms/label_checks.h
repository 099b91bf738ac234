#pragma once
//! \file label_checks.h
//! \brief Checks that a label volume is what a command assumes: a label mask (not an image), labels of the
//! chosen convention, and bones that the field of view does not cut. Each check either throws a one-line
//! InvalidInput that says what is wrong and what would fit, or returns what it found for the caller to flag.
//! No geometry here: voxel indices only (the volume's own i, j, k).
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "osteomap/core/labels.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! Limits of a plausible label mask.
struct LabelMapLimits {
  int max_labels = 500;  //!< more distinct non-zero values than this: an image, not a mask
};

//! Where one label lies: its voxels' index bounding box (inclusive), their count and the sum of their indices
//! (exact integers: the mean index is index_sum / voxels).
struct LabelBox {
  Index3 lo{std::numeric_limits<std::int64_t>::max(), std::numeric_limits<std::int64_t>::max(),
            std::numeric_limits<std::int64_t>::max()};
  Index3 hi{-1, -1, -1};  //!< inclusive
  std::int64_t voxels = 0;
  Index3 index_sum{0, 0, 0};
  //! Adds the voxels i0 … i1 − 1 of row (j, k).
  void add_run(std::int64_t i0, std::int64_t i1, std::int64_t j, std::int64_t k);
  void merge(const LabelBox& other);
};

//! The box of every non-zero label, in one pass over the volume (parallel over slices; the same result for
//! any thread count). Analyses that visit each label in turn take their crops from it instead of scanning
//! the whole volume once per label.
std::map<int, LabelBox> label_boxes(const LabelVolume& labels);

//! The box of one label (label_boxes' entry; an empty box, voxels = 0, when the label is absent).
LabelBox label_box(const LabelVolume& labels, int label);

//! Throws when the volume does not look like a label mask: negative values (CT in HU has them, masks do not)
//! or more than `max_labels` distinct non-zero values ("is this an image?"). Non-integer values never reach
//! a LabelVolume (read_labels refuses them). The message starts with what was found, e.g.
//! "holds 2113 distinct values, 1024 of them negative (min -1024): is this an image rather than a label
//! mask?". \throw InvalidInput (no input set: the caller names the file with reraise_within).
void require_label_map(const LabelVolume& labels, const LabelMapLimits& limits = {});

//! Per label present, where it touches the border of the volume: "i=0", "i=max", "j=0", … (labels that do
//! not touch it are absent). A bone that touches the border is cut by the field of view.
std::map<int, std::vector<std::string>> labels_at_border(const LabelVolume& labels);

//! "i=0, k=max" (for messages and reports).
std::string join_border_axes(const std::vector<std::string>& axes);

//! The conventions (other than None) under which every label of `present` has a name and at least one is a
//! vertebra, in the table's order.
std::vector<LabelConvention> spine_conventions_that_fit(const std::vector<int>& present);

//! The conventions (other than None) that fit the mask itself, in the table's order: every label present
//! has a name, at least one is a vertebra or the convention's merged-vertebrae label (total_mr's 19), and
//! the vertebrae lie in cranio-caudal order (require_vertebra_order, `min_step_mm`), one per label
//! (require_one_vertebra_per_label). Finer than the label-list overload: a `total_mr` mask is named by
//! `totalseg` too, but there its back muscles would be C2–C5 side by side, so only `total_mr` fits it.
std::vector<LabelConvention> spine_conventions_that_fit(const std::map<int, LabelBox>& boxes,
                                                        const Grid& grid, double min_step_mm = 5.0);

//! Throws when the labels do not fit `convention` for a spine analysis: a label the convention does not name
//! (listed, with the conventions that would fit), a merged-vertebrae label (total_mr: "per-level analysis
//! needs a per-level mask"), or no vertebra at all. Labels the convention names but that are not vertebrae
//! (ribs, organs) are fine: the analysis ignores them.
//! \throw InvalidInput
void require_spine_convention(const std::vector<int>& present, LabelConvention convention);

//! Throws when vertebrae of the convention do not lie in cranio-caudal order: for the labels `vertebrae`
//! sorted by spine_level, each centroid (mean of its voxel centres, world mm, RAS+: z superior) must lie at
//! least `min_step_mm` above the next one. Adjacent vertebral centroids are ≥ 10 mm apart along the spine
//! (the smallest adult vertebral bodies, cervical, are ~14 mm high with their disc), so ≥ 5 mm in z with the
//! spine tilted by up to 60°. Catches masks of another convention whose ids happen to be vertebra ids there
//! (a `total_mr` mask read as `totalseg`: left/right back muscles become C2–C5 side by side).
//! \throw InvalidInput naming the two labels and their heights.
void require_vertebra_order(const LabelVolume& labels, const std::vector<int>& vertebrae,
                            LabelConvention convention, double min_step_mm = 5.0);
//! The same from the mask's label_boxes (their index sums) and grid.
void require_vertebra_order(const std::map<int, LabelBox>& boxes, const Grid& grid,
                            const std::vector<int>& vertebrae, LabelConvention convention,
                            double min_step_mm = 5.0);

//! Throws when a vertebra label spans more than `max_height_mm` from foot to head (world z, RAS+, over the
//! corners of its box): one label holding several levels (every vertebra merged into one label, or two or
//! three levels a segmenter did not split). The vertebrae of the real masks osteomap is checked on span
//! 39–56 mm with their processes (VerSe, TotalSegmentator, TPTBox; 58 mm by their boxes); 100 mm is
//! almost twice the tallest, and two lumbar levels already span ~85 mm, three ~120 mm.
//! \throw InvalidInput naming the label and its height.
void require_one_vertebra_per_label(const std::map<int, LabelBox>& boxes, const Grid& grid,
                                    const std::vector<int>& vertebrae, LabelConvention convention,
                                    double max_height_mm = 100.0);

//! require_spine_convention, then require_vertebra_order and require_one_vertebra_per_label of every
//! vertebra present, on a mask's label_boxes and grid: the checks of a spine analysis. The hint of either
//! message names the conventions that fit the mask itself (the boxes overload of spine_conventions_that_fit),
//! e.g. "labels 49 (C2) and 48 (C3) are not in cranio-caudal order (…): the mask does not hold vertebrae of
//! --convention totalseg (the labels fit --convention total_mr)". \throw InvalidInput
void require_spine_mask(const std::map<int, LabelBox>& boxes, const Grid& grid, LabelConvention convention,
                        double min_step_mm = 5.0);

}  // namespace osteomap
