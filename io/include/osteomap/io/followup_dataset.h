#pragma once
//! \file followup_dataset.h
//! \brief Follow-up exam pairs of a cohort: the pairs' CSV manifest, one `osteomap followup` per pair (in
//! parallel: `osteomap followup --manifest`), a failed pair recorded, and the data-set step that joins the
//! pairs' tables (`osteomap followup-dataset`, the workflow's followup_dataset rule: one implementation).
//!
//! Layout: the data set's folder OUT holds OUT/<subject>/ per pair (what `osteomap followup --out
//! OUT/<subject>` writes: bones.csv, sites.csv, oedema_sites.csv, summary.json, meshes/), or
//! OUT/<subject>/failed.json for a pair whose input was refused or whose registration did not converge, and
//! the data-set tables:
//! - followup_pairs.csv: subject, status ("ok" or "failed: <the error>"), folder (relative to OUT);
//! - followup_bones.csv, followup_sites.csv, followup_oedema_sites.csv: every ok pair's bones.csv, sites.csv,
//!   oedema_sites.csv with a leading `subject` column, the pairs' lines as they are (same bytes), in the
//!   data set's order; the header is the first ok pair's (another pair's different header is refused: run
//!   with other options). An empty file when no ok pair has that table.
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/io/jobs.h"

namespace osteomap::io {

//! One exam pair of a manifest; paths as osteomap reads them (relative ones resolved against the manifest's
//! folder).
struct FollowupPairFiles {
  std::string subject, baseline_image, baseline_labels, followup_image, followup_labels;
};

//! Reads `subject,baseline_image,baseline_labels,followup_image,followup_labels` (any column order, more
//! columns ignored). \throw IoError when unreadable; InvalidInput naming the line for a missing column, an
//! empty, unsafe (not a plain folder name) or repeated subject, or a path that does not exist.
std::vector<FollowupPairFiles> read_followup_manifest(const std::string& path);

//! Writes DIR/failed.json (atomically; DIR created): {"subject", the four paths, "status": "failed",
//! "reason": error.what(), "error": its type, "exit_code"} — the fields workflow/scripts/run_case.py
//! records. \throw IoError.
void write_followup_failure(const std::string& dir, const FollowupPairFiles& pair, const Error& error,
                            int exit_code);

struct FollowupDatasetResult {
  std::vector<std::string> subjects;  //!< in the data set's order
  std::vector<std::string> status;    //!< per subject: "ok" or "failed: <reason>"
  int failed = 0;
  std::vector<std::string> files;  //!< the tables written, relative to out_dir
};

//! The data-set step: reads each pair folder (its failed.json, else its tables; a folder with neither is a
//! failed pair, "no bones.csv or failed.json") and writes the tables above into out_dir. The subject of a
//! folder is its failed.json's, else the folder's name.
//! \throw InvalidInput when no folder is given, a subject appears twice or the pairs' tables have different
//!        headers; IoError from reading and writing.
FollowupDatasetResult write_followup_dataset(const std::vector<std::string>& pair_dirs,
                                             const std::string& out_dir);

struct FollowupManifestJob {
  std::vector<FollowupPairFiles> pairs;
  std::string out_dir;  //!< the data set: out_dir/<subject>/ per pair and the tables
  FollowupJob job;      //!< options, formats, convention, normalize, progress, invocation (paths unused)
};
struct FollowupManifestResult {
  std::vector<FollowupJobResult> pairs;  //!< per pair in order (empty for a failed one)
  std::vector<std::string> errors;       //!< per pair: "" or the error that was recorded
  FollowupDatasetResult dataset;
};

//! Runs every pair as run_followup_job into out_dir/<subject> (the pairs in parallel; each pair's files are
//! the bytes of `osteomap followup --out out_dir/<subject>` up to summary.json's provenance, for any thread
//! count), records a pair that fails on its input (InvalidInput, IoError, TopologyError: exit code 2) or
//! does not converge (NotConverged: 4) with write_followup_failure and removes its stale tables, then
//! write_followup_dataset. \throw InvalidOption (a bad option is no pair's fault); other errors are recorded.
FollowupManifestResult run_followup_manifest_job(const FollowupManifestJob& job);

}  // namespace osteomap::io
