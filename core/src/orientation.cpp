#include "osteomap/core/orientation.h"

#include <Eigen/SVD>
#include <cctype>
#include <cmath>

#include "osteomap/core/errors.h"

namespace osteomap {

std::array<char, 3> axis_codes(const Grid& grid) {
  // nibabel.orientations.io_orientation followed by ornt2axcodes with labels (L,R), (P,A), (I,S).
  Mat3 rs = grid.linear();
  for (int c = 0; c < 3; ++c) {
    const double zoom = rs.col(c).norm();
    if (zoom > 0) rs.col(c) /= zoom;
  }
  Eigen::JacobiSVD<Mat3> svd(rs, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 r = svd.matrixU() * svd.matrixV().transpose();  // closest orthogonal matrix (polar decomposition)
  static const char pos[3] = {'R', 'A', 'S'};
  static const char neg[3] = {'L', 'P', 'I'};
  std::array<char, 3> codes{'?', '?', '?'};
  for (int in = 0; in < 3; ++in) {
    int out = 0;
    for (int o = 1; o < 3; ++o)
      if (std::abs(r(o, in)) > std::abs(r(out, in))) out = o;  // first maximum, as numpy.argmax
    codes[std::size_t(in)] = r(out, in) < 0 ? neg[out] : pos[out];
    r.row(out).setZero();
  }
  return codes;
}

std::string axis_codes_string(const std::array<char, 3>& codes) {
  return std::string(codes.begin(), codes.end());
}

std::array<char, 3> parse_axis_codes(const std::string& text) {
  std::string letters;
  for (char c : text) {
    if (c == ',' || c == ' ' || c == '\t') continue;
    letters += char(std::toupper(static_cast<unsigned char>(c)));
  }
  const std::string bad =
      "invalid axis codes '" + text + "' (expected three of R/L, A/P, S/I, e.g. PIR or R,A,S)";
  if (letters.size() != 3) throw InvalidInput(bad);
  std::array<char, 3> codes{};
  bool seen[3] = {false, false, false};
  for (std::size_t i = 0; i < 3; ++i) {
    const char c = letters[i];
    const int axis = (c == 'R' || c == 'L')   ? 0
                     : (c == 'A' || c == 'P') ? 1
                     : (c == 'S' || c == 'I') ? 2
                                              : -1;
    if (axis < 0 || seen[axis]) throw InvalidInput(bad);
    seen[axis] = true;
    codes[i] = c;
  }
  return codes;
}

}  // namespace osteomap
