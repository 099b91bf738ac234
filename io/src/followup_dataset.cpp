// Follow-up pairs of a cohort: manifest, one run per pair in parallel, the data-set tables.
#include "osteomap/io/followup_dataset.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <exception>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "internal/csv.h"
#include "internal/report_table.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/output_folder.h"

namespace osteomap::io {

namespace fs = std::filesystem;
using internal::ojson;

namespace {

//! A CSV cell as CsvTable writes it (RFC 4180: quoted when it holds a comma, a quote or a line break).
std::string csv_cell(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw IoError("cannot open", p.string());
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw IoError("read failed", p.string());
  return ss.str();
}

//! The lines of a table (without their "\n"); a last line without one kept.
std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    out.push_back(text.substr(pos, nl == std::string::npos ? std::string::npos : nl - pos));
    if (nl == std::string::npos) break;
    pos = nl + 1;
  }
  return out;
}

constexpr const char* kTables[3] = {"bones", "sites", "oedema_sites"};

}  // namespace

std::vector<FollowupPairFiles> read_followup_manifest(const std::string& path) {
  const std::string header = "subject,baseline_image,baseline_labels,followup_image,followup_labels";
  const std::vector<std::string> names{"subject", "baseline_image", "baseline_labels", "followup_image",
                                       "followup_labels"};
  std::vector<FollowupPairFiles> out;
  for (const internal::ManifestRow& r :
       internal::read_manifest(path, names, {}, "empty manifest (expected a header " + header + ")",
                               "the header must name the columns " + header, "the manifest lists no pair")) {
    for (std::size_t k = 1; k < names.size(); ++k) {
      const std::string& p = r.cell.at(names[k]);
      if (p.empty()) throw InvalidInput("no " + names[k], r.where);
      if (!fs::exists(p))
        throw InvalidInput("no such file or folder '" + p + "' (" + names[k] + ")", r.where);
    }
    FollowupPairFiles f;
    f.subject = r.subject;
    f.baseline_image = r.cell.at("baseline_image");
    f.baseline_labels = r.cell.at("baseline_labels");
    f.followup_image = r.cell.at("followup_image");
    f.followup_labels = r.cell.at("followup_labels");
    out.push_back(f);
  }
  return out;
}

void write_followup_failure(const std::string& dir, const FollowupPairFiles& pair, const Error& error,
                            int exit_code) {
  internal::write_failure_json(dir,
                               {{"subject", pair.subject},
                                {"baseline_image", pair.baseline_image},
                                {"baseline_labels", pair.baseline_labels},
                                {"followup_image", pair.followup_image},
                                {"followup_labels", pair.followup_labels}},
                               error, exit_code);
}

FollowupDatasetResult write_followup_dataset(const std::vector<std::string>& pair_dirs,
                                             const std::string& out_dir) {
  if (pair_dirs.empty()) throw InvalidInput("followup-dataset: no pair folder given");
  const fs::path dest = fs::absolute(out_dir);
  FollowupDatasetResult res;
  std::string pairs = "subject,status,folder\n";
  std::string tables[3];
  std::string first_header[3], first_from[3];
  std::set<std::string> seen;
  bool any_ok = false;
  for (const std::string& d : pair_dirs) {
    const fs::path dir(d);
    const fs::path failed = dir / "failed.json";
    std::string subject = dir.filename().string();
    if (subject.empty()) subject = dir.parent_path().filename().string();
    std::string status = "ok";
    if (fs::is_regular_file(failed)) {
      ojson j;
      try {
        j = ojson::parse(read_text(failed));
      } catch (const ojson::exception& e) {
        throw IoError(std::string("not valid JSON (") + e.what() + ")", failed.string());
      }
      if (j.contains("subject") && j["subject"].is_string()) subject = j["subject"].get<std::string>();
      status = "failed: " + (j.contains("reason") && j["reason"].is_string()
                                 ? j["reason"].get<std::string>()
                                 : std::string("(no reason recorded)"));
    } else if (!fs::is_regular_file(dir / "bones.csv")) {
      status = "failed: " + d + ": no bones.csv or failed.json (the pair did not run or did not finish)";
    }
    if (!seen.insert(subject).second)
      throw InvalidInput("subject '" + subject + "' appears twice in the data set", d);
    const std::string folder =
        fs::absolute(dir).lexically_normal().lexically_relative(dest.lexically_normal()).generic_string();
    pairs += csv_cell(subject) + "," + csv_cell(status) + "," + csv_cell(folder) + "\n";
    res.subjects.push_back(subject);
    res.status.push_back(status);
    if (status != "ok") {
      ++res.failed;
      continue;
    }
    const bool first = !any_ok;
    any_ok = true;
    for (int t = 0; t < 3; ++t) {
      const fs::path p = dir / (std::string(kTables[t]) + ".csv");
      const bool has = fs::is_regular_file(p);
      if (first) {
        if (!has) continue;
        first_from[t] = p.string();
      } else if (has != !first_from[t].empty()) {
        throw InvalidInput(std::string(has ? "has " : "has no ") + kTables[t] + ".csv, unlike " +
                               (first_from[t].empty() ? "the first pair" : first_from[t]) +
                               " (run with other options?)",
                           d);
      }
      if (!has) continue;
      const std::vector<std::string> lines = lines_of(read_text(p));
      if (lines.empty()) throw InvalidInput("empty table", p.string());
      if (first) {
        first_header[t] = lines[0];
        tables[t] = "subject," + lines[0] + "\n";
      } else if (lines[0] != first_header[t]) {
        throw InvalidInput("its columns differ from " + first_from[t] + "'s (run with other options?)",
                           p.string());
      }
      for (std::size_t i = 1; i < lines.size(); ++i) tables[t] += csv_cell(subject) + "," + lines[i] + "\n";
    }
  }
  ensure_directory(out_dir);
  auto write = [&](const std::string& name, const std::string& text) {
    write_file_atomically((dest / name).string(),
                          [&](std::ostream& os) { os.write(text.data(), std::streamsize(text.size())); });
    res.files.push_back(name);
  };
  write("followup_pairs.csv", pairs);
  for (int t = 0; t < 3; ++t) write(std::string("followup_") + kTables[t] + ".csv", tables[t]);
  return res;
}

FollowupManifestResult run_followup_manifest_job(const FollowupManifestJob& job) {
  if (job.pairs.empty()) throw InvalidInput("followup --manifest: no pair");
  FollowupManifestResult res;
  const std::size_t n = job.pairs.size();
  res.pairs.resize(n);
  res.errors.resize(n);
  std::vector<std::exception_ptr> bad_option(n);
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
    const FollowupPairFiles& p = job.pairs[i];
    FollowupJob j = job.job;
    j.baseline_image = p.baseline_image;
    j.baseline_labels = p.baseline_labels;
    j.followup_image = p.followup_image;
    j.followup_labels = p.followup_labels;
    j.out_dir = (fs::path(job.out_dir) / p.subject).string();
    if (job.job.progress) {
      const Progress inner = job.job.progress;
      const std::string prefix = p.subject + ": ";
      j.progress = [inner, prefix](const std::string& line) { inner(prefix + line); };
    }
    try {
      res.pairs[i] = run_followup_job(j);
      std::error_code ec;
      fs::remove(fs::path(j.out_dir) / "failed.json", ec);  // a stale record of an earlier run
    } catch (const InvalidOption&) {
      bad_option[i] = std::current_exception();
    } catch (const Error& e) {
      for (const char* stale : {"summary.json", "bones.csv", "sites.csv", "oedema_sites.csv"}) {
        std::error_code ec;
        fs::remove(fs::path(j.out_dir) / stale, ec);
      }
      write_followup_failure(j.out_dir, p, e, dynamic_cast<const NotConverged*>(&e) ? 4 : 2);
      res.errors[i] = e.what();
    }
  });
  for (std::size_t i = 0; i < n; ++i)
    if (bad_option[i]) std::rethrow_exception(bad_option[i]);
  std::vector<std::string> dirs;
  for (const auto& p : job.pairs) dirs.push_back((fs::path(job.out_dir) / p.subject).string());
  res.dataset = write_followup_dataset(dirs, job.out_dir);
  return res;
}

}  // namespace osteomap::io
