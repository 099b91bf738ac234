#pragma once
//! \file spine_dataset.h
//! \brief The spine analysis of a data set: every case through analyse_spine, then the (T, HU) outlier scores
//! within each subject and, per vertebral level, across subjects. World millimetres throughout.
//!
//! Cases are loaded on demand through a callback (reading files is the caller's business, e.g.
//! osteomap::io::load_spine_case), so that a data set never needs all its volumes in memory at once and the
//! library does not depend on the file formats. Cases run in parallel (TBB) and the result does not depend on
//! the thread count. A case whose loading or analysis throws an osteomap::Error is reported as Failed with
//! the error's text and the others go on (with `fail_fast`, the first such error is thrown instead); any
//! other exception is a bug and propagates.
//!
//! Outliers (spine_outliers.h): within a subject, every vertebra is one VertebraPairs of group = subject and
//! level = spine_level(label) (VerSe ids: C1 = 1 … L6 = 25, S1 = 26); across subjects, group = the
//! vertebra's name (all L1s together, …). Features: the region means (vertebrae with status Ok), the
//! trabecular mean (Ok or NoRegions), and T1–T3 only under RegionMethod::Paper when the vertebra is stable
//! (the canal method's regions are not made by T_k; unstable thresholds would make false outliers).
//! Truncated and failed vertebrae and the sacral ones (level ≥ 26: S1, sacrum) are Excluded.
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "osteomap/algorithms/spine.h"
#include "osteomap/algorithms/spine_outliers.h"
#include "osteomap/core/enum_names.h"

namespace osteomap {

//! The data of one case, as the loader returns it.
struct SpineCaseData {
  ImageVolume image;                 //!< CT (HU) or MRI on the mask's grid
  LabelVolume labels;                //!< vertebra mask
  std::map<int, Vec3> centroids_mm;  //!< body centroids given (world mm) per mask label; others estimated
  std::shared_ptr<const LabelVolume> reference;  //!< reference subregions (SpineOptions::reference), or null
};

//! One case of a data set.
struct SpineCase {
  std::string subject;                  //!< subject id, unique within the data set
  std::function<SpineCaseData()> load;  //!< reads the case; throws osteomap::Error naming the file
  std::string labels_input;  //!< what analyse_spine's errors are about (e.g. the mask's path); "" = nothing
};

enum class CaseStatus { Ok, Failed };
template <>
struct EnumNames<CaseStatus> {
  static constexpr const char* what = "case status";
  static constexpr std::array<EnumName<CaseStatus>, 2> names{
      {{CaseStatus::Ok, "ok"}, {CaseStatus::Failed, "failed"}}};
};

struct SpineCaseResult {
  std::string subject;
  CaseStatus status = CaseStatus::Ok;
  std::string reason;                   //!< the error's text when Failed
  SpineAnalysis analysis;               //!< empty when Failed
  std::vector<VertebraOutlier> within;  //!< per vertebra of `analysis`, against the subject's other vertebrae
  std::vector<VertebraOutlier> dataset;  //!< per vertebra, against the same vertebra of the other subjects
};

struct SpineDatasetOptions {
  SpineOptions spine;            //!< per case (its centroids_mm is replaced by each case's own)
  SpineOutlierOptions outliers;  //!< criterion_names are filled in from spine.map.criteria
  bool fail_fast = false;        //!< the first failing case throws (a single-case job: nothing is written)
  bool parallel = true;          //!< cases in parallel (TBB); identical results either way
  //! Called once per case after it is loaded (from worker threads: must be thread-safe).
  std::function<void(const SpineCase&, const SpineCaseData&)> on_case_loaded;
};

struct SpineDatasetResult {
  std::vector<SpineCaseResult> cases;  //!< in input order
  int failed_cases = 0;
};

//! Analyses every case and scores the outliers (see the file comment).
//! \throw InvalidInput on duplicate subject ids; with fail_fast, the first case's error (same type and
//! input).
SpineDatasetResult analyse_spine_dataset(const std::vector<SpineCase>& cases,
                                         const SpineDatasetOptions& options = {});

//! The outlier step alone, on analysed cases (fills `within` and `dataset` of every case). Exposed so that a
//! data-set step can score cases analysed separately (e.g. one process per subject).
void score_spine_outliers(std::vector<SpineCaseResult>& cases, const SpineOutlierOptions& options,
                          const std::vector<MapCriterion>& criteria, LabelConvention convention);

}  // namespace osteomap
