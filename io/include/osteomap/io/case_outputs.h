#pragma once
//! \file case_outputs.h
//! \brief The data-set step of a cohort run one process per subject (`osteomap spine-dataset`, the Snakemake
//! workflow in workflow/): read back the output folders of single-case `osteomap spine` runs, score the
//! outliers across subjects with the library's score_spine_outliers, and write the data-set report with the
//! same writer as `osteomap spine --manifest` (write_spine_report). World millimetres, NIfTI RAS+.
//!
//! Round trip. A case is rebuilt from its summary.json, whose numbers are written at full precision (JSON,
//! shortest text that reads back to the same double), so every figure the tables, the plots and the outlier
//! scores use is the double the case's run computed: on the same subjects, run with the same options, the
//! data-set files (vertebrae.csv, regions.csv, subjects.csv, plots/th_*.svg, plots/trabecular.svg,
//! plots/cohort_*.svg, and summary.json up to its provenance block) are byte for byte those of
//! `osteomap spine --manifest` when each case's folder is `<out>/<subject>`
//! (tests/cli/test_cli_spine_dataset.cpp). Not rebuilt: meshes and density curves (the case folders keep
//! them; the data-set summary lists them).
//!
//! Failed cases. A case whose run failed on its input records itself with `failed.json` (write_spine_failure:
//! `osteomap spine --record-failure`): subject, inputs and the error's text, which becomes its row of
//! subjects.csv exactly as the in-process data set writes it. A folder with neither summary.json nor
//! failed.json is listed as failed ("no summary.json or failed.json").
#include <limits>
#include <string>
#include <vector>

#include "osteomap/algorithms/spine_dataset.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/jobs.h"
#include "osteomap/io/provenance.h"
#include "osteomap/io/reports.h"

namespace osteomap::io {

//! Writes DIR/failed.json (atomically; DIR created): {"subject", "image", "labels", "centroids", "status":
//! "failed", "reason": error.what(), "error": its type, "exit_code"}. \throw IoError.
void write_spine_failure(const std::string& dir, const SpineCaseFiles& files, const Error& error,
                         int exit_code);

//! One case folder read back.
struct SpineCaseOutput {
  std::string folder;
  SpineCaseFiles files;    //!< subject and input paths as the case's run recorded them (out_subdir unused)
  SpineCaseResult result;  //!< status, reason and the analysis (no meshes, no density curves); within and
                           //!< dataset as the case's run scored them (within its subject only)
  std::vector<std::vector<std::string>> vertebra_files;  //!< per vertebra, its files relative to `folder`
  bool has_options = false;     //!< false for a failed case (failed.json records no options)
  SpineDatasetOptions options;  //!< the options written in summary.json (what the report writer needs)
  std::string options_key;      //!< those options as JSON text, to check that cases agree
};

//! Reads one case folder: summary.json of a single-case spine run, else failed.json, else a failed case
//! named after the folder. \throw IoError / InvalidInput naming the file when summary.json is unreadable,
//! is not a spine summary of one case, or was written by an osteomap without the fields needed.
SpineCaseOutput read_spine_case_output(const std::string& folder);

struct SpineDatasetJob {
  std::vector<std::string> case_dirs;  //!< in the data set's order (the manifest's)
  std::string out_dir;
  //! Robust score above which a vertebra is an outlier; NaN = the cases' own (outlier_rule in summary.json).
  double outlier_threshold = std::numeric_limits<double>::quiet_NaN();
  bool plots = true;
  Progress progress;
  Invocation invocation;  //!< the command line, for summary.json's provenance (empty for a library call)
};

struct SpineDatasetJobResult {
  SpineDatasetResult result;
  std::vector<std::string> files;
  Provenance provenance;
};

//! Reads every case folder, scores the outliers within and across subjects, writes the data-set report
//! (write_spine_report with the cases' files listed, not rewritten) into out_dir.
//! \throw InvalidInput when no case folder is given, two folders hold the same subject, or the cases ran
//!        with different options (criteria, convention, region method, density, trabecular, stability or
//!        outlier rules: their figures would not be comparable); IoError from the reading and writing.
SpineDatasetJobResult run_spine_dataset_job(const SpineDatasetJob& job);

}  // namespace osteomap::io
