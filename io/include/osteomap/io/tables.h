#pragma once
//! \file tables.h
//! \brief CSV tables with deterministic number formatting, written atomically.
#include <string>
#include <vector>

namespace osteomap::io {

//! A table of text cells; numbers are formatted by the add_* helpers so that the same values always give
//! the same bytes ("%.6g"-like for doubles, "nan" for NaN).
class CsvTable {
 public:
  explicit CsvTable(std::vector<std::string> columns);
  //! Starts a new row; then add cells in column order.
  CsvTable& row();
  CsvTable& add(const std::string& text);
  CsvTable& add(double value, int decimals = 3);
  CsvTable& add(long long value);
  CsvTable& add(int value) { return add(static_cast<long long>(value)); }
  std::size_t rows() const { return rows_.size(); }
  //! The whole table as CSV text (RFC 4180 quoting where needed). \throw std::logic_error on a short row.
  std::string str() const;
  //! Writes it atomically. \throw IoError.
  void write(const std::string& path) const;

 private:
  std::vector<std::string> columns_;
  std::vector<std::vector<std::string>> rows_;
};

//! Fixed-point text of a double with `decimals` digits; "nan"/"inf"/"-inf" for non-finite values. Never
//! truncated (DBL_MAX gives its 309 integer digits).
std::string format_number(double value, int decimals = 3);

//! A number for a one-line message: 6 significant digits, exponent form when large or small ("1.79769e+308",
//! "1e-10", "0.5", "-24"); "nan"/"inf"/"-inf" for non-finite values.
std::string format_short(double value);

}  // namespace osteomap::io
