#include "osteomap/io/verse.h"

#include <Eigen/SVD>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <set>

#include "osteomap/core/errors.h"
#include "osteomap/io/atomic_file.h"

namespace osteomap::io {

namespace {

using nlohmann::json;
using ojson = nlohmann::ordered_json;  // keeps "label", "X", "Y", "Z" in the VerSe order

// Python's json module writes NaN and ±Infinity as bare tokens, which are not JSON. Outside string literals,
// NaN becomes null (a skipped entry) and ±Infinity the string "Infinity" (rejected as a malformed
// coordinate).
std::string sanitize_python_json(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      out += c;
      if (c == '\\' && i + 1 < text.size()) {
        out += text[++i];
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
      out += c;
      continue;
    }
    auto starts = [&](const char* token) {
      return text.compare(i, std::char_traits<char>::length(token), token) == 0;
    };
    if (starts("-NaN") || starts("NaN")) {
      out += "null";
      i += starts("-NaN") ? 3 : 2;
    } else if (starts("-Infinity") || starts("Infinity")) {
      out += "\"Infinity\"";
      i += starts("-Infinity") ? 8 : 7;
    } else {
      out += c;
    }
  }
  return out;
}

// A coordinate: a finite number, or NaN (null, "NaN", "nan") meaning "no centroid" (returns false).
bool coordinate(const json& v, double& out, const std::string& where) {
  if (v.is_null()) return false;
  if (v.is_string()) {
    std::string s = v.get<std::string>();
    for (char& ch : s) ch = char(std::tolower(static_cast<unsigned char>(ch)));
    if (s == "nan") return false;
    throw InvalidInput(where + " is the string \"" + v.get<std::string>() + "\", not a number");
  }
  if (!v.is_number()) throw InvalidInput(where + " is not a number");
  out = v.get<double>();
  if (std::isnan(out)) return false;
  if (!std::isfinite(out)) throw InvalidInput(where + " is infinite");
  return true;
}

std::string codes_with_commas(const std::array<char, 3>& c) {
  return std::string() + c[0] + "," + c[1] + "," + c[2];
}

}  // namespace

namespace {

std::vector<VertebraCentroid> read_centroids(const std::string& path, const Grid& grid,
                                             const std::string& assume_direction) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw IoError(path + ": cannot open centroid file: " + std::strerror(errno));
  const std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (f.bad()) throw IoError(path + ": read failed");
  json doc;
  try {
    doc = json::parse(sanitize_python_json(text));
  } catch (const json::exception& e) {  // parse_error, and out_of_range 406 for a number such as 1e400
    throw IoError(path + ": not a valid JSON file (" + e.what() + ")");
  }
  if (!doc.is_array())
    throw InvalidInput(path + ": not a VerSe centroid file (the top level is not a JSON array)");

  // Direction: element 0 of current files; assumed by the caller for old ones.
  std::size_t first = 0;
  std::array<char, 3> direction{};
  if (!doc.empty() && doc[0].is_object() && doc[0].contains("direction")) {
    const json& d = doc[0]["direction"];
    std::string joined;
    if (d.is_array()) {
      for (const json& c : d) {
        if (!c.is_string()) throw InvalidInput(path + ": \"direction\" must be an array of three axis codes");
        joined += c.get<std::string>() + ",";
      }
    } else if (d.is_string()) {
      joined = d.get<std::string>();
    } else {
      throw InvalidInput(path + ": \"direction\" must be an array of three axis codes");
    }
    try {
      direction = parse_axis_codes(joined);
    } catch (const InvalidInput& e) {
      throw InvalidInput(path + ": \"direction\": " + e.what());
    }
    first = 1;
  } else if (!assume_direction.empty()) {
    direction = parse_axis_codes(assume_direction);
  } else {
    throw InvalidInput(path +
                       ": no \"direction\" element (an old VerSe challenge centroid file, whose coordinate "
                       "convention is ambiguous); state the axis codes of its voxel frame to read it");
  }
  const std::array<char, 3> grid_codes = axis_codes(grid);
  if (direction != grid_codes)
    throw InvalidInput(path + ": centroid direction " + codes_with_commas(direction) +
                       (first == 1 ? " (from the file)" : " (assumed)") +
                       " disagrees with the image grid's axis codes " + codes_with_commas(grid_codes) +
                       ": the centroids belong to an image in another orientation");

  std::vector<VertebraCentroid> out;
  std::set<int> labels;
  for (std::size_t e = first; e < doc.size(); ++e) {
    const json& item = doc[e];
    const std::string where = path + ": element " + std::to_string(e);
    if (!item.is_object()) throw InvalidInput(where + " is not an object");
    if (item.contains("direction")) throw InvalidInput(where + ": a \"direction\" element must come first");
    if (!item.contains("label")) throw InvalidInput(where + " has no \"label\"");
    const json& l = item["label"];
    if (!l.is_number()) throw InvalidInput(where + ": \"label\" is not a number");
    const double lv = l.get<double>();
    if (!(lv >= 1 && lv <= 1e6) || lv != std::floor(lv))
      throw InvalidInput(where + ": \"label\" " + l.dump() + " is not a positive integer");
    const int label = int(lv);
    Vec3 voxel;
    bool present = true;
    for (int a = 0; a < 3; ++a) {
      const char* key = a == 0 ? "X" : a == 1 ? "Y" : "Z";
      if (!item.contains(key))
        throw InvalidInput(where + " (label " + std::to_string(label) + ") has no \"" + key + "\"");
      if (!coordinate(item[key], voxel[a], where + " (label " + std::to_string(label) + "): \"" + key + "\""))
        present = false;
    }
    if (!present) continue;  // NaN centroid: the vertebra has none
    if (!labels.insert(label).second)
      throw InvalidInput(where + ": label " + std::to_string(label) + " appears twice");
    out.push_back({label, voxel, grid.to_world(voxel)});
  }
  return out;
}

}  // namespace

std::vector<VertebraCentroid> read_verse_centroids(const std::string& path, const Grid& grid,
                                                   const std::string& assume_direction) {
  // Every exception of nlohmann::json (type_error, out_of_range, ...) and of the standard library is
  // translated here, naming the file: none escapes as an internal error.
  try {
    return read_centroids(path, grid, assume_direction);
  } catch (const Error&) {
    throw;
  } catch (const json::exception& e) {
    throw InvalidInput(path + ": malformed centroid file (" + e.what() + ")");
  } catch (const std::bad_alloc&) {
    throw IoError(path + ": out of memory reading the centroid file");
  } catch (const std::exception& e) {
    throw InvalidInput(path + ": malformed centroid file (" + e.what() + ")");
  }
}

void write_verse_centroids(const std::string& path, const Grid& grid,
                           const std::vector<VertebraCentroid>& centroids) {
  ojson doc = ojson::array();
  const std::array<char, 3> codes = axis_codes(grid);
  ojson direction = ojson::array();
  for (char c : codes) direction.push_back(std::string(1, c));
  ojson head = ojson::object();
  head["direction"] = direction;
  doc.push_back(head);
  std::set<int> labels;
  for (const VertebraCentroid& c : centroids) {
    if (!c.world_mm.allFinite())
      throw InvalidInput(path + ": label " + std::to_string(c.label) + ": non-finite centroid position");
    if (!labels.insert(c.label).second)
      throw InvalidInput(path + ": label " + std::to_string(c.label) + " given twice");
    const Vec3 v = grid.to_index(c.world_mm);
    ojson item = ojson::object();
    item["label"] = c.label;
    item["X"] = v[0];
    item["Y"] = v[1];
    item["Z"] = v[2];
    doc.push_back(item);
  }
  write_file_atomically(path, [&](std::ostream& os) { os << doc.dump() << '\n'; });
}

}  // namespace osteomap::io
