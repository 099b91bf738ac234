#include "osteomap/io/tables.h"

#include <cmath>
#include <cstdio>
#include <ostream>
#include <stdexcept>

#include "osteomap/io/atomic_file.h"

namespace osteomap::io {

std::string format_number(double v, int decimals) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  // Sized by snprintf itself: DBL_MAX at 3 decimals is 313 characters (a 64-byte buffer cut it).
  const int n = std::snprintf(nullptr, 0, "%.*f", decimals, v);
  std::string s(std::size_t(n > 0 ? n : 0), '\0');
  std::snprintf(s.data(), s.size() + 1, "%.*f", decimals, v);
  if (s.find_first_not_of("-0.") == std::string::npos)
    s = decimals > 0 ? "0." + std::string(std::size_t(decimals), '0') : "0";
  return s;  // "-0.000" normalised to "0.000"
}

std::string format_short(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

CsvTable::CsvTable(std::vector<std::string> columns) : columns_(std::move(columns)) {}

CsvTable& CsvTable::row() {
  rows_.emplace_back();
  return *this;
}

CsvTable& CsvTable::add(const std::string& text) {
  if (rows_.empty()) rows_.emplace_back();
  rows_.back().push_back(text);
  return *this;
}

CsvTable& CsvTable::add(double value, int decimals) {
  return add(format_number(value, decimals));
}

CsvTable& CsvTable::add(long long value) {
  return add(std::to_string(value));
}

namespace {
std::string quoted(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}
}  // namespace

std::string CsvTable::str() const {
  std::string out;
  auto line = [&](const std::vector<std::string>& cells) {
    for (std::size_t i = 0; i < cells.size(); ++i) out += (i ? "," : "") + quoted(cells[i]);
    out += "\n";
  };
  line(columns_);
  for (const auto& r : rows_) {
    if (r.size() != columns_.size())
      throw std::logic_error("CSV row has " + std::to_string(r.size()) + " cells for " +
                             std::to_string(columns_.size()) + " columns");
    line(r);
  }
  return out;
}

void CsvTable::write(const std::string& path) const {
  const std::string text = str();
  write_file_atomically(path, [&](std::ostream& o) { o << text; });
}

}  // namespace osteomap::io
