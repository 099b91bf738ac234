#pragma once
//! \file csv.h
//! \brief The manifests' CSV helpers shared by the spine cases (cases.cpp) and the follow-up pairs
//! (followup_dataset.cpp): one line split with RFC 4180 quotes, the subject ids that are safe as a folder
//! name under an output folder, and the manifest reader both use.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"

namespace osteomap::io::internal {

//! Splits one CSV line (RFC 4180 quotes: "" inside a quoted cell is one quote; a trailing \r is dropped).
inline std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out(1);
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"')
        out.back() += '"', ++i;
      else if (c == '"')
        quoted = false;
      else
        out.back() += c;
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.emplace_back();
    } else if (c != '\r') {
      out.back() += c;
    }
  }
  return out;
}

//! A subject id that is safe as a folder name under the output folder: not empty, not . or .., no path
//! separator or NUL.
inline bool safe_subject(const std::string& s) {
  if (s.empty() || s == "." || s == "..") return false;
  for (char c : s)
    if (c == '/' || c == '\\' || c == '\0') return false;
  return true;
}

//! One row of a manifest: its cells by column name, the path columns resolved, and where it is.
struct ManifestRow {
  std::string subject;
  std::map<std::string, std::string> cell;  //!< every named column but subject ("" when the line is short)
  std::string where;                        //!< "manifest.csv:7", for messages
};

//! Reads a CSV manifest: a header naming at least the `required` columns (the first is the subject) and
//! maybe the `optional` ones, then one row per non-blank line. Each row's subject must be safe as a folder
//! name (safe_subject) and unique; every other cell is a path, resolved against the manifest's folder unless
//! it is empty or absolute. The caller checks that the files exist (its own messages). \throw IoError when
//! the manifest cannot be opened; InvalidInput naming the manifest for an empty file
//! (`empty_message`), a header without a required column (`header_message`) or no row (`no_rows_message`),
//! and naming path:line for an unsafe or repeated subject.
inline std::vector<ManifestRow> read_manifest(const std::string& path,
                                              const std::vector<std::string>& required,
                                              const std::vector<std::string>& optional,
                                              const std::string& empty_message,
                                              const std::string& header_message,
                                              const std::string& no_rows_message) {
  namespace fs = std::filesystem;
  std::ifstream in(path);
  if (!in) throw IoError("cannot open the manifest", path);
  const fs::path base = fs::path(path).parent_path();
  std::string line;
  if (!std::getline(in, line)) throw InvalidInput(empty_message, path);
  const std::vector<std::string> head = split_csv(line);
  std::map<std::string, int> col;
  for (const auto* names : {&required, &optional})
    for (const auto& name : *names) {
      const auto it = std::find(head.begin(), head.end(), name);
      if (it != head.end())
        col[name] = int(it - head.begin());
      else if (names == &required)
        throw InvalidInput(header_message, path);
    }
  std::vector<ManifestRow> out;
  std::set<std::string> seen;
  for (int n = 2; std::getline(in, line); ++n) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::vector<std::string> cells = split_csv(line);
    ManifestRow r;
    r.where = path + ":" + std::to_string(n);
    for (const auto& [name, c] : col) {
      const std::string v = c < int(cells.size()) ? cells[std::size_t(c)] : std::string();
      if (name == required.front())
        r.subject = v;
      else
        r.cell[name] = v.empty() || fs::path(v).is_absolute() ? v : (base / v).string();
    }
    if (!safe_subject(r.subject))
      throw InvalidInput("subject '" + r.subject + "' is empty or not a plain folder name", r.where);
    if (!seen.insert(r.subject).second)
      throw InvalidInput("subject '" + r.subject + "' appears twice", r.where);
    out.push_back(std::move(r));
  }
  if (out.empty()) throw InvalidInput(no_rows_message, path);
  return out;
}

}  // namespace osteomap::io::internal
