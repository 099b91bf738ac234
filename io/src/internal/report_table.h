#pragma once
// One column list per report table: the same list writes the CSV file and the JSON rows of summary.json, so
// the two can never disagree on a name, a value or a unit.
#include <cmath>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/io/tables.h"

namespace osteomap::io::internal {

using ojson = nlohmann::ordered_json;

//! One value of a table: text, an integer, a real with its CSV decimals, or a flag (CSV 1/0, JSON bool).
struct Cell {
  enum class Kind { Text, Integer, Real, Flag };
  Kind kind = Kind::Text;
  std::string text;
  long long integer = 0;
  double real = 0.0;
  int decimals = 3;
  bool flag = false;
};
inline Cell text(std::string s) {
  Cell c;
  c.text = std::move(s);
  return c;
}
inline Cell integer(long long v) {
  Cell c;
  c.kind = Cell::Kind::Integer;
  c.integer = v;
  return c;
}
inline Cell real(double v, int decimals) {
  Cell c;
  c.kind = Cell::Kind::Real;
  c.real = v;
  c.decimals = decimals;
  return c;
}
inline Cell flag(bool v) {
  Cell c;
  c.kind = Cell::Kind::Flag;
  c.flag = v;
  return c;
}

//! JSON of a real: the number at full precision, null when not finite.
inline ojson json_number(double v) {
  return std::isfinite(v) ? ojson(v) : ojson();
}

inline ojson to_json(const Cell& c) {
  switch (c.kind) {
    case Cell::Kind::Text:
      return c.text;
    case Cell::Kind::Integer:
      return c.integer;
    case Cell::Kind::Real:
      return json_number(c.real);
    case Cell::Kind::Flag:
      return c.flag;
  }
  return {};
}

template <class Row>
class ReportTable {
 public:
  using Getter = std::function<Cell(const Row&)>;

  ReportTable& add(std::string name, Getter get) {
    columns_.emplace_back(std::move(name), std::move(get));
    return *this;
  }

  std::vector<std::string> names() const {
    std::vector<std::string> out;
    for (const auto& c : columns_) out.push_back(c.first);
    return out;
  }

  CsvTable csv(const std::vector<Row>& rows) const {
    CsvTable t(names());
    for (const Row& r : rows) {
      t.row();
      for (const auto& c : columns_) {
        const Cell v = c.second(r);
        switch (v.kind) {
          case Cell::Kind::Text:
            t.add(v.text);
            break;
          case Cell::Kind::Integer:
            t.add(v.integer);
            break;
          case Cell::Kind::Real:
            t.add(v.real, v.decimals);
            break;
          case Cell::Kind::Flag:
            t.add(v.flag ? 1LL : 0LL);
            break;
        }
      }
    }
    return t;
  }

  ojson json(const Row& r) const {
    ojson o = ojson::object();
    for (const auto& c : columns_) o[c.first] = to_json(c.second(r));
    return o;
  }

  ojson json(const std::vector<Row>& rows) const {
    ojson a = ojson::array();
    for (const Row& r : rows) a.push_back(json(r));
    return a;
  }

 private:
  std::vector<std::pair<std::string, Getter>> columns_;
};

//! Writes JSON text (2-space indent, trailing newline) atomically.
void write_json(const std::string& path, const ojson& j);

//! The name of an osteomap::Error's type ("InvalidInput", "IoError", …; "Error" for the base), as
//! failed.json and the data-set tables record it.
const char* error_type(const Error& e);

//! dir/failed.json (dir created) of a case or a pair that failed: `inputs` (the subject and its input
//! paths, in order), then "status": "failed", "reason" (the error's message), "error" (error_type) and
//! "exit_code".
void write_failure_json(const std::string& dir, ojson inputs, const Error& error, int exit_code);

}  // namespace osteomap::io::internal
