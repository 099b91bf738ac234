#pragma once
//! \file report_html.h
//! \brief The interactive report: one self-contained `report.html` for an output folder of `osteomap map`,
//! `mesh`, `spine`, `followup` or `demo`, that opens offline (no network: three.js is inlined).
//!
//! The page shows every mesh of the run in a WebGL view (orbit: drag rotates, right drag / shift drag pans,
//! wheel zooms), coloured by any per-vertex property of the meshes (categorical ones — region, map_status,
//! label, component, followup_site — with a legend, continuous ones with a colour bar and its range), the
//! value under the pointer, and beside it the run's tables (every CSV as an HTML table), plots (the SVGs of
//! plots/ inlined as they are), spine T1–T3 per vertebra, the follow-up ε slider (v:tex_diff + ε·v:geom_norm
//! recomputed in the page) and the provenance (summary.json, pretty-printed). A demo folder (sub-folders that
//! are runs) makes one report with a section per sub-run: one file to share; meshes repeated across the
//! sub-runs (the same vertebra in meshes/, texture/, spine/) and repeated property arrays are stored once.
//!
//! Encoding of the meshes: data.arrays[i] = {elem, stride, data}, data the base64 of the array's
//! little-endian bytes; when ReportOptions::compress, of its zlib stream after delta coding when stride > 0
//! (d = x[i] − x[i − stride] as a signed elem-byte integer, stored zigzag: 2d for d ≥ 0, −2d − 1 else;
//! the first `stride` values kept; a property is stored with stride 0, no delta, when that deflates smaller)
//! and a split into byte planes (every value's byte 0, then every byte 1,
//! …); the page inflates them with the browser's DecompressionStream:
//! - positions: uint16 per axis over the mesh's bounding box, x = min + q·step with step = extent / 65535;
//!   the error is at most step / 2 per axis (ReportResult::max_position_error_mm);
//! - faces: Uint32Array of vertex indices, 3 per triangle, exact;
//! - properties: uint16 over the property's range, value = min + q·step, step = range / 65534, q = 65535 for
//!   a non-finite value; integer properties whose range is under 65535 are exact (step 1), and so are float
//!   ones whose values are all integers (grey levels of an integer CT in HU). The error is at
//!   most step / 2. Linear voxel indices (v:voxel_*) and v:normal_out are left out (not viewable values),
//!   and v:followup_eps_<ε> when v:tex_diff and v:geom_norm are present (the ε slider recomputes them).
#include <cstdint>
#include <string>
#include <vector>

namespace osteomap::io {

struct ReportOptions {
  //! three.js (three.min.js) to inline; empty: the environment variable OSTEOMAP_THREE_JS, else the file
  //! CMake found at configure time (Debian libjs-three: /usr/share/javascript/three/three.min.js).
  std::string three_js;
  bool compress = true;  //!< deflate the arrays (zlib); false: plain base64 (larger file)
  std::string title;     //!< page title; empty: "osteomap report: <folder name>"
  //! A data set: the first N subjects with meshes get their meshes in the page (the others are listed
  //! without them); −1 = all. See write_report.
  int max_subjects = 25;
};

struct ReportResult {
  std::string path;                    //!< the report written (DIR/report.html)
  std::uintmax_t bytes = 0;            //!< its size
  std::vector<std::string> runs;       //!< "<kind> <sub-folder>" per section, e.g. "spine spine"
  int meshes = 0;                      //!< meshes shown (over every section)
  int arrays = 0;                      //!< distinct encoded arrays stored (after de-duplication)
  std::uintmax_t raw_array_bytes = 0;  //!< their bytes before delta coding, deflate and base64
  double max_position_error_mm = 0;    //!< the largest quantisation bound (step / 2) over the meshes' axes
  std::vector<std::string> notes;      //!< files left out and why; failed subjects, missing case folders
  // A data set only:
  std::vector<std::string> subjects;           //!< subjects (then pairs) whose meshes are in the page
  std::vector<std::string> subjects_left_out;  //!< listed without meshes: failed, missing, over max_subjects
  std::vector<std::string> failed_subjects;    //!< status "failed: …" in the data set's summary.json
};

//! Writes DIR/report.html atomically (nothing is written on error).
//!
//! A data set (DIR is the output of `osteomap spine --verse/--manifest` or `osteomap spine-dataset`, or a
//! workflow's OUT: its summary.json lists several subjects, or lists files in case folders): the page has a
//! section for the data set (its tables, plots/ and summary.json, no mesh) and one per subject, whose meshes
//! are the files its summary.json lists for its vertebrae (PLY preferred), its plots those listed too, and
//! its table its rows of vertebrae.csv (or the case folder's own tables when that folder is a spine run of
//! its own); a subject selector and the list of every subject with its status. A failed subject, a missing
//! case folder or listed file is named in the page and in `notes`; subjects beyond
//! ReportOptions::max_subjects are listed without their meshes (in `notes` too). Follow-up exam pairs are
//! subjects of the page too: those of DIR/followup_pairs.csv (`followup --manifest`, `followup-dataset`) or,
//! beside a spine data set, of DIR/followup/followup_pairs.csv (the workflow's OUT), each ok pair's folder a
//! section (a followup run), a failed or missing one named. Any other folder gives the same page as before
//! data sets were handled, byte for byte.
//! \throw InvalidInput when DIR is not an osteomap output folder or holds no mesh; IoError when a file
//!        cannot be read or three.js is not found (naming the path and OSTEOMAP_THREE_JS).
ReportResult write_report(const std::string& dir, const ReportOptions& options = {});

//! The three.js file write_report would inline (see ReportOptions::three_js). Does not check that it exists.
std::string resolve_three_js(const ReportOptions& options);

// --- encoding helpers (the page's format; tests decode the page with them) -------------------------------
std::string base64_encode(const std::string& bytes);
//! \throw InvalidInput on a character outside the base64 alphabet or a bad length.
std::string base64_decode(const std::string& text);
//! zlib stream of `bytes` (level 9, deterministic).
std::string deflate_bytes(const std::string& bytes);
//! \throw InvalidInput on a corrupt stream.
std::string inflate_bytes(const std::string& zlib_stream);

//! uint16 quantisation of a property (see the file comment); `integer`: values are integers (exact when the
//! range is under 65535).
struct QuantisedValues {
  double min = 0, step = 1;
  std::vector<std::uint16_t> q;
  double value(std::size_t i) const;  //!< NaN for q = 65535
};
QuantisedValues quantise_values(const std::vector<double>& values, bool integer);

}  // namespace osteomap::io
