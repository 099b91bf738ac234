// A spine data set: cases through analyse_spine (in parallel), then outliers within and across subjects.
#include "osteomap/algorithms/spine_dataset.h"

#include <tbb/parallel_for.h>

#include <cmath>
#include <set>

#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"

namespace osteomap {

namespace {

void analyse_case(const SpineCase& c, const SpineDatasetOptions& o, SpineCaseResult& r) {
  if (!c.load) throw InvalidInput("no loader for this case", c.subject);
  const SpineCaseData data = c.load();
  if (o.on_case_loaded) o.on_case_loaded(c, data);
  SpineOptions opt = o.spine;
  opt.centroids_mm = data.centroids_mm;
  opt.reference = data.reference;
  if (o.spine.progress)  // each line names its subject
    opt.progress = [&c, &o](const std::string& line) { o.spine.progress(c.subject + " " + line); };
  try {
    r.analysis = analyse_spine(data.image, data.labels, opt);
  } catch (const InvalidInput& e) {
    if (c.labels_input.empty()) throw;
    e.reraise_within(c.labels_input);
  }
}

}  // namespace

void score_spine_outliers(std::vector<SpineCaseResult>& cases, const SpineOutlierOptions& options,
                          const std::vector<MapCriterion>& criteria, LabelConvention convention) {
  std::vector<VertebraPairs> within, across;
  std::vector<std::pair<std::size_t, std::size_t>> where;
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const auto& a = cases[i].analysis;
    for (std::size_t j = 0; j < a.vertebrae.size(); ++j) {
      const auto& v = a.vertebrae[j];
      VertebraPairs p;
      p.group = cases[i].subject;
      p.level = spine_level(v.label, convention);
      const bool ok = v.status == VertebraStatus::Ok;
      // T_k enter only when they make the regions (the paper rule) and are stable.
      const bool use_t =
          ok && a.region_method == RegionMethod::Paper && (!v.stability_checked || v.stability.stable);
      for (int k = 0; k < 3; ++k)
        p.t_mm[std::size_t(k)] = use_t ? v.density.density.t_mm[std::size_t(k)] : NAN;
      for (std::size_t q = 0; q < a.criteria.size(); ++q) {
        std::array<double, 3> m{NAN, NAN, NAN};
        if (ok)
          for (int k = 0; k < 3; ++k) m[std::size_t(k)] = v.region_stats[std::size_t(k)].criteria[q].mean;
        p.mean_by_criterion.push_back(m);
      }
      if (v.status == VertebraStatus::Ok || v.status == VertebraStatus::NoRegions)
        p.trabecular_mean = v.trabecular.mean;
      if (v.status == VertebraStatus::Truncated)
        p.excluded = "truncated: cut by the field of view";
      else if (v.status == VertebraStatus::Failed)
        p.excluded = "failed";
      else if (p.level >= 26)  // S1 / sacrum (VerSe ids), not a free vertebra of the lumbar trend
        p.excluded = "sacral: not compared with the free vertebrae";
      within.push_back(p);
      p.group = v.name;
      across.push_back(p);
      where.emplace_back(i, j);
    }
  }
  for (auto& c : cases) {
    c.within.assign(c.analysis.vertebrae.size(), {});
    c.dataset.assign(c.analysis.vertebrae.size(), {});
  }
  if (within.empty()) return;
  SpineOutlierOptions o = options;
  o.criterion_names.clear();
  for (MapCriterion m : criteria) o.criterion_names.push_back(to_string(m));
  const auto w = spine_outliers(within, o);
  const auto d = spine_outliers(across, o);
  for (std::size_t n = 0; n < where.size(); ++n) {
    cases[where[n].first].within[where[n].second] = w[n];
    cases[where[n].first].dataset[where[n].second] = d[n];
  }
}

SpineDatasetResult analyse_spine_dataset(const std::vector<SpineCase>& cases,
                                         const SpineDatasetOptions& options) {
  std::set<std::string> ids;
  for (const auto& c : cases)
    if (!ids.insert(c.subject).second)
      throw InvalidInput("subject id '" + c.subject + "' appears twice in the data set");
  SpineDatasetResult res;
  res.cases.resize(cases.size());
  for (std::size_t i = 0; i < cases.size(); ++i) res.cases[i].subject = cases[i].subject;
  auto run = [&](std::size_t i) {
    if (options.fail_fast) {
      analyse_case(cases[i], options, res.cases[i]);
      return;
    }
    try {
      analyse_case(cases[i], options, res.cases[i]);
    } catch (const Error& e) {  // a bad case; anything else is a bug and propagates
      res.cases[i].status = CaseStatus::Failed;
      res.cases[i].reason = e.what();
      res.cases[i].analysis = {};
    }
  };
  if (options.parallel && cases.size() > 1)
    tbb::parallel_for(std::size_t(0), cases.size(), run, tbb::simple_partitioner());
  else
    for (std::size_t i = 0; i < cases.size(); ++i) run(i);
  for (const auto& c : res.cases) res.failed_cases += c.status != CaseStatus::Ok;
  score_spine_outliers(res.cases, options.outliers, options.spine.map.criteria, options.spine.convention);
  return res;
}

}  // namespace osteomap
