#pragma once
// Helpers of the command-line tests: running the osteomap program with stdout and stderr kept apart, reading
// and writing files, folder listings, CSV parsing.
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "support.h"

namespace osteomap::test {

inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

inline void write_text(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary);
  f << bytes;
  REQUIRE(f.good());
}

//! A path in double quotes, for a shell command line.
inline std::string q(const std::string& path) {
  return "\"" + path + "\"";
}

struct Run {
  int rc = -1;
  std::string out, err;
};

//! Runs osteomap with the given arguments; stdout and stderr captured separately.
inline Run run(const TempDir& d, const std::string& args) {
  static int n = 0;
  const std::string o = d.str("run" + std::to_string(n) + ".out"),
                    e = d.str("run" + std::to_string(n) + ".err");
  ++n;
  const std::string cmd = std::string("\"") + OSTEOMAP_EXE + "\" " + args + " >" + q(o) + " 2>" + q(e);
  const int status = std::system(cmd.c_str());
  Run r;
  r.rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = read_text(o);
  r.err = read_text(e);
  std::filesystem::remove(o);
  std::filesystem::remove(e);
  return r;
}

//! A summary.json's bytes up to its "provenance" block, the last key (provenance.h): the one part that
//! differs between two runs (times, threads, the command line). Everything before it must be byte-identical
//! for any thread count; a file without the block fails the test.
inline std::string summary_without_provenance(const std::filesystem::path& p) {
  const std::string text = read_text(p);
  const std::size_t at = text.rfind(",\n  \"provenance\": {");
  REQUIRE(at != std::string::npos);
  REQUIRE(text.find("\n  \"", at + 4) == std::string::npos);  // nothing after it at the top level
  return text.substr(0, at);
}

//! A file's bytes, summary.json without its provenance block (summary_without_provenance).
inline std::string comparable_bytes(const std::filesystem::path& p) {
  return p.filename() == "summary.json" ? summary_without_provenance(p) : read_text(p);
}

//! Names of the entries of a folder.
inline std::set<std::string> listing(const std::filesystem::path& dir) {
  std::set<std::string> s;
  for (const auto& e : std::filesystem::directory_iterator(dir)) s.insert(e.path().filename().string());
  return s;
}

//! A CSV file as a header and rows of cells (RFC 4180 quotes handled).
struct Csv {
  std::vector<std::string> header;
  std::vector<std::map<std::string, std::string>> rows;
};

inline std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> cells(1);
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cells.back() += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cells.back() += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      cells.emplace_back();
    } else {
      cells.back() += c;
    }
  }
  return cells;
}

inline Csv read_csv(const std::filesystem::path& p) {
  Csv csv;
  std::istringstream in(read_text(p));
  std::string line;
  REQUIRE(std::getline(in, line));
  csv.header = split_csv_line(line);
  while (std::getline(in, line)) {
    const auto cells = split_csv_line(line);
    REQUIRE(cells.size() == csv.header.size());
    std::map<std::string, std::string> row;
    for (std::size_t i = 0; i < cells.size(); ++i) row[csv.header[i]] = cells[i];
    csv.rows.push_back(row);
  }
  return csv;
}

//! The vertex property names of a PLY file (its header's `property` lines of the vertex element, without x,
//! y, z), in file order: what a user's tool sees on our meshes.
inline std::vector<std::string> ply_vertex_properties(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::vector<std::string> out;
  std::string line;
  bool vertex = false;
  while (std::getline(f, line) && line != "end_header") {
    std::istringstream is(line);
    std::string w, type, name;
    is >> w;
    if (w == "element") {
      is >> name;
      vertex = name == "vertex";
    } else if (w == "property" && vertex) {
      is >> type >> name;
      if (name != "x" && name != "y" && name != "z") out.push_back(name);
    }
  }
  return out;
}

}  // namespace osteomap::test
