#pragma once
//! \file csv.h
//! \brief The manifests' CSV helpers shared by the spine cases (cases.cpp) and the follow-up pairs
//! (followup_dataset.cpp): one line split with RFC 4180 quotes, and the subject ids that are safe as a
//! folder name under an output folder.
#include <string>
#include <vector>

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

}  // namespace osteomap::io::internal
