//! \file mesh_io.cpp
//! \brief Mesh readers and writers (see mesh_io.h).
//!
//! Design notes:
//! - PLY and legacy VTK are read and written by the small hand parsers below, not by CGAL::IO::read_PLY /
//!   write_PLY: CGAL 5.5 reserves memory for the element counts of the header before reading (a header
//!   claiming 10^12 vertices is a bad_alloc), reports failures as a bare `false`, maps nx/ny/nz to "v:normal"
//!   rather than "v:normal_out", keeps every PLY integer type (int16, uint32...) as its own property type and
//!   writes properties in insertion order. CGAL has no legacy VTK polydata reader without VTK itself.
//! - OFF (ASCII) and OBJ are parsed here too, so that a NaN coordinate or a bad face index gives the same
//!   InvalidInput as in PLY (CGAL's stream readers fail on "nan" and report only `false`; its OBJ reader
//!   accepts an index one past the last vertex). Binary OFF, 4OFF and nOFF are refused (IoError): CGAL's
//!   read_OFF would resize its arrays to the header counts before reading, so a corrupt header is a
//!   bad_alloc.
//! - STL is read with CGAL::IO::read_STL, then merged and oriented with Polygon_mesh_processing
//!   (repair_polygon_soup, orient_polygon_soup). OFF and OBJ are written with CGAL::IO::write_OFF / write_OBJ
//!   at 17 significant digits, so coordinates round-trip exactly.
//! - Polygons are triangulated here (triangulate_polygon), not by PMP::triangulate_faces, which computes a
//!   face normal that overflows to NaN for coordinates near 1e308 (or 6.5e19, 1e150, subnormals) and then
//!   crashes in GMP or the constrained triangulation.
//! - The Surface_mesh is built directly in its halfedge arrays (build_surface_mesh) once the soup is known
//!   to be an oriented 2-manifold: PMP::polygon_soup_to_polygon_mesh goes through Euler::add_face, which is
//!   quadratic in the valence of a vertex.
//! - Strict mode (the default): the file must describe an oriented 2-manifold as it is: a face with a
//! repeated
//!   vertex, an edge shared by three faces, two faces running along an edge in the same direction
//!   (inconsistent orientation) or a vertex where several fans of faces meet is InvalidInput, naming the face
//!   or vertex. Repair mode (MeshReadOptions) repairs such soups with orient_polygon_soup and reports what it
//!   did; per-vertex properties follow their vertex (a duplicated vertex copies its original's values).
//! - An inside-out closed mesh (negative enclosed volume) is refused or reoriented (every face reversed), as
//!   the options say; it is never taken silently.
//! - Vertex order is preserved (vertex i of the file is Vertex_index(i); repair mode appends duplicates);
//!   unreferenced vertices are kept as isolated vertices. Face and vertex numbers in messages are 0-based.
//! - read_mesh builds into a fresh mesh and moves it into the caller's only on success.
//!
//! Type rule for vertex properties read from PLY and VTK (so that our own output round-trips):
//!   float → float, double → double, uchar / uint8 / unsigned_char (and VTK bit) → std::uint8_t,
//!   every other integer type (char, short, ushort, int, uint, long, vtktypeint64...) → std::int32_t
//!   (a value outside the int32 range is InvalidInput).
//! A property whose "v:" name is taken by Surface_mesh (v:point, v:connectivity, v:removed), or by the
//! normals, or repeats an earlier one, is not imported. PLY list properties of vertices, VTK arrays with more
//! than one component (except NORMALS, which become v:normal_out), cell data and FIELD arrays outside
//! POINT_DATA are skipped (a FIELD block under POINT_DATA, the layout osteomap writes, is read).
#include "osteomap/io/mesh_io.h"

#include <CGAL/IO/STL.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/repair_polygon_soup.h>
#include <CGAL/Surface_mesh/IO/OFF.h>
#include <CGAL/boost/graph/IO/OBJ.h>
#include <CGAL/exceptions.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <string_view>
#include <utility>

#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/atomic_file.h"

namespace osteomap::io {

namespace {

namespace fs = std::filesystem;
namespace PMP = CGAL::Polygon_mesh_processing;

using Polygon = std::vector<std::size_t>;

// ---------------------------------------------------------------------------------------------------------
// Small helpers
// ---------------------------------------------------------------------------------------------------------

bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> split(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && is_space(s[i])) ++i;
    const std::size_t b = i;
    while (i < s.size() && !is_space(s[i])) ++i;
    if (i > b) out.push_back(s.substr(b, i - b));
  }
  return out;
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = char(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i])))
      return false;
  return true;
}

//! Shortens a piece of a corrupt file for quoting it in a one-line message.
std::string quote(std::string_view s) {
  std::string out;
  for (char c : s.substr(0, 40)) out += (c >= 0x20 && c < 0x7f) ? c : '?';
  if (s.size() > 40) out += "...";
  return "'" + out + "'";
}

//! A double for a one-line message: at most 10 significant digits ("1e+308", not 309 digits).
std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

//! Parses a whole token as a double ("nan" and "inf" included; out-of-range values become ±inf or 0).
bool parse_double(std::string_view s, double& v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty() || s.front() == '+') return false;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (p != s.data() + s.size()) return false;
  if (ec == std::errc::result_out_of_range) {
    v = std::strtod(std::string(s).c_str(), nullptr);
    return true;
  }
  return ec == std::errc();
}

bool parse_count(std::string_view s, std::uint64_t& v) {
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return ec == std::errc() && p == s.data() + s.size();
}

//! Index of a vertex from a value read from a file; negative or absurd values map to "out of range".
std::size_t to_index(double v) {
  return (v >= 0 && v < 9.0e18) ? static_cast<std::size_t>(v) : std::numeric_limits<std::size_t>::max();
}

bool host_is_little_endian() {
  const std::uint16_t one = 1;
  unsigned char b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

// ---------------------------------------------------------------------------------------------------------
// Scalar types of PLY and VTK
// ---------------------------------------------------------------------------------------------------------

enum class Scalar { Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, UInt64, Float32, Float64, Bit };

std::size_t scalar_size(Scalar t) {
  switch (t) {
    case Scalar::Int8:
    case Scalar::UInt8:
    case Scalar::Bit:
      return 1;
    case Scalar::Int16:
    case Scalar::UInt16:
      return 2;
    case Scalar::Int32:
    case Scalar::UInt32:
    case Scalar::Float32:
      return 4;
    case Scalar::Int64:
    case Scalar::UInt64:
    case Scalar::Float64:
      return 8;
  }
  return 1;
}

bool is_integer(Scalar t) {
  return t != Scalar::Float32 && t != Scalar::Float64;
}

double scalar_min(Scalar t) {
  switch (t) {
    case Scalar::Int8:
      return -128.0;
    case Scalar::Int16:
      return -32768.0;
    case Scalar::Int32:
      return -2147483648.0;
    case Scalar::Int64:
      return -9223372036854775808.0;
    default:
      return 0.0;
  }
}

double scalar_max(Scalar t) {
  switch (t) {
    case Scalar::Int8:
      return 127.0;
    case Scalar::UInt8:
      return 255.0;
    case Scalar::Bit:
      return 1.0;
    case Scalar::Int16:
      return 32767.0;
    case Scalar::UInt16:
      return 65535.0;
    case Scalar::Int32:
      return 2147483647.0;
    case Scalar::UInt32:
      return 4294967295.0;
    case Scalar::Int64:
      return 9223372036854775807.0;
    case Scalar::UInt64:
      return 18446744073709551615.0;
    default:
      return std::numeric_limits<double>::infinity();
  }
}

//! Decodes one binary value (Bit is not decoded here: it is packed).
double decode(const unsigned char* p, Scalar t, bool big_endian) {
  const std::size_t n = scalar_size(t);
  std::uint64_t raw = 0;
  if (big_endian) {
    for (std::size_t i = 0; i < n; ++i) raw = (raw << 8) | p[i];
  } else {
    for (std::size_t i = n; i-- > 0;) raw = (raw << 8) | p[i];
  }
  switch (t) {
    case Scalar::Int8:
      return double(static_cast<std::int8_t>(static_cast<std::uint8_t>(raw)));
    case Scalar::UInt8:
    case Scalar::Bit:
      return double(static_cast<std::uint8_t>(raw));
    case Scalar::Int16:
      return double(static_cast<std::int16_t>(static_cast<std::uint16_t>(raw)));
    case Scalar::UInt16:
      return double(static_cast<std::uint16_t>(raw));
    case Scalar::Int32:
      return double(static_cast<std::int32_t>(static_cast<std::uint32_t>(raw)));
    case Scalar::UInt32:
      return double(static_cast<std::uint32_t>(raw));
    case Scalar::Int64:
      return double(static_cast<std::int64_t>(raw));
    case Scalar::UInt64:
      return double(raw);
    case Scalar::Float32: {
      const auto u = static_cast<std::uint32_t>(raw);
      float f;
      std::memcpy(&f, &u, 4);
      return f;
    }
    case Scalar::Float64: {
      double d;
      std::memcpy(&d, &raw, 8);
      return d;
    }
  }
  return 0.0;
}

bool ply_scalar(std::string_view name, Scalar& t) {
  static const std::pair<const char*, Scalar> table[] = {
      {"char", Scalar::Int8},      {"int8", Scalar::Int8},       {"uchar", Scalar::UInt8},
      {"uint8", Scalar::UInt8},    {"short", Scalar::Int16},     {"int16", Scalar::Int16},
      {"ushort", Scalar::UInt16},  {"uint16", Scalar::UInt16},   {"int", Scalar::Int32},
      {"int32", Scalar::Int32},    {"uint", Scalar::UInt32},     {"uint32", Scalar::UInt32},
      {"float", Scalar::Float32},  {"float32", Scalar::Float32}, {"double", Scalar::Float64},
      {"float64", Scalar::Float64}};
  for (const auto& [n, s] : table)
    if (name == n) {
      t = s;
      return true;
    }
  return false;
}

bool vtk_scalar(std::string_view name, Scalar& t) {
  // vtkIdType arrays are written as 32-bit ints by the legacy writer; "long" is taken as LP64.
  static const std::pair<const char*, Scalar> table[] = {{"bit", Scalar::Bit},
                                                         {"unsigned_char", Scalar::UInt8},
                                                         {"char", Scalar::Int8},
                                                         {"signed_char", Scalar::Int8},
                                                         {"short", Scalar::Int16},
                                                         {"unsigned_short", Scalar::UInt16},
                                                         {"int", Scalar::Int32},
                                                         {"unsigned_int", Scalar::UInt32},
                                                         {"long", Scalar::Int64},
                                                         {"unsigned_long", Scalar::UInt64},
                                                         {"vtkidtype", Scalar::Int32},
                                                         {"float", Scalar::Float32},
                                                         {"double", Scalar::Float64},
                                                         {"vtktypeint8", Scalar::Int8},
                                                         {"vtktypeuint8", Scalar::UInt8},
                                                         {"vtktypeint16", Scalar::Int16},
                                                         {"vtktypeuint16", Scalar::UInt16},
                                                         {"vtktypeint32", Scalar::Int32},
                                                         {"vtktypeuint32", Scalar::UInt32},
                                                         {"vtktypeint64", Scalar::Int64},
                                                         {"vtktypeuint64", Scalar::UInt64},
                                                         {"vtktypefloat32", Scalar::Float32},
                                                         {"vtktypefloat64", Scalar::Float64}};
  const std::string l = lower(name);
  for (const auto& [n, s] : table)
    if (l == n) {
      t = s;
      return true;
    }
  return false;
}

// ---------------------------------------------------------------------------------------------------------
// What a reader produces before it becomes a Surface_mesh
// ---------------------------------------------------------------------------------------------------------

enum class PropKind { Float, Double, Int32, UInt8, Normal };

//! The type rule of the file header (see the top of this file).
PropKind kind_of(Scalar t) {
  switch (t) {
    case Scalar::Float32:
      return PropKind::Float;
    case Scalar::Float64:
      return PropKind::Double;
    case Scalar::UInt8:
    case Scalar::Bit:
      return PropKind::UInt8;
    default:
      return PropKind::Int32;
  }
}

struct RawProperty {
  std::string name;  // without "v:"
  PropKind kind;
  std::vector<double> values;
};

struct RawMesh {
  std::vector<Point3> points;
  std::vector<Polygon> polygons;
  std::vector<RawProperty> properties;
  std::vector<Vector3> normals;  // empty or one per point
  std::string header_text;       // comments and titles, where a SPACE=RAS / SPACE=LPS tag is looked for
};

//! Names a file reader must not import as "v:<name>".
std::set<std::string> reserved_names() {
  return {"point", "connectivity", "removed"};
}

// ---------------------------------------------------------------------------------------------------------
// Reader: a cursor over the whole file, for text and binary, with one-line messages naming the file
// ---------------------------------------------------------------------------------------------------------

class Reader {
 public:
  Reader(const std::string& path, const std::string& data) : path_(path), data_(data) {}

  //! Where the reader is, for messages: "vertex 12, property x".
  struct Where {
    const char* element = nullptr;
    std::uint64_t index = 0;
    const std::string* property = nullptr;
  };
  Where where;

  [[noreturn]] void fail(const std::string& what) const { throw IoError(path_ + ": " + what + context()); }
  [[noreturn]] void invalid(const std::string& what) const {
    throw InvalidInput(path_ + ": " + what + context());
  }

  std::size_t remaining() const { return data_.size() - pos_; }
  bool at_end() const { return pos_ >= data_.size(); }
  std::size_t offset() const { return pos_; }

  void skip_space() {
    while (pos_ < data_.size() && is_space(data_[pos_])) ++pos_;
  }
  //! Next whitespace-separated token, "" at the end of the file.
  std::string_view token() {
    skip_space();
    const std::size_t b = pos_;
    while (pos_ < data_.size() && !is_space(data_[pos_])) ++pos_;
    return std::string_view(data_).substr(b, pos_ - b);
  }
  //! Rest of the current line without its "\n" or "\r\n"; moves past the line end.
  std::string_view line() {
    const std::size_t b = pos_;
    const std::size_t e = data_.find('\n', b);
    const std::size_t end = e == std::string::npos ? data_.size() : e;
    pos_ = e == std::string::npos ? data_.size() : e + 1;
    std::string_view l(data_.data() + b, end - b);
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    return l;
  }
  //! Whether the next token (after white space) is `kw`, case-insensitively; consumes nothing.
  bool next_is(std::string_view kw) const {
    std::size_t p = pos_;
    while (p < data_.size() && is_space(data_[p])) ++p;
    if (data_.size() - p < kw.size() || !iequals(std::string_view(data_).substr(p, kw.size()), kw))
      return false;
    return p + kw.size() == data_.size() || is_space(data_[p + kw.size()]);
  }
  //! `n` raw bytes. \throw IoError when the file ends first.
  const unsigned char* bytes(std::size_t n) {
    if (n > remaining())
      fail("truncated: " + std::to_string(n) + " bytes needed at offset " + std::to_string(pos_) + ", " +
           std::to_string(remaining()) + " left");
    const auto* p = reinterpret_cast<const unsigned char*>(data_.data() + pos_);
    pos_ += n;
    return p;
  }
  //! One value of type `t`: a text token or binary bytes.
  double value(Scalar t, bool binary, bool big_endian) {
    if (binary) return decode(bytes(scalar_size(t)), t, big_endian);
    const std::string_view tok = token();
    if (tok.empty()) fail("truncated: unexpected end of file");
    double v;
    if (!parse_double(tok, v)) fail("corrupt: " + quote(tok) + " is not a number");
    if (is_integer(t) && (v != std::floor(v) || v < scalar_min(t) || v > scalar_max(t)))
      fail("corrupt: " + quote(tok) + " is not a valid integer of the declared type");
    return v;
  }

 private:
  std::string context() const {
    if (!where.element) return {};
    std::string s = std::string(" (") + where.element + " " + std::to_string(where.index);
    if (where.property) s += ", property " + *where.property;
    return s + ")";
  }

  const std::string& path_;
  const std::string& data_;
  std::size_t pos_ = 0;
};

//! a·b, or an IoError when it overflows (counts read from a corrupt header).
std::uint64_t checked_mul(const Reader& r, std::uint64_t a, std::uint64_t b) {
  if (b != 0 && a > std::numeric_limits<std::uint64_t>::max() / b) r.fail("corrupt: count too large");
  return a * b;
}

// ---------------------------------------------------------------------------------------------------------
// PLY
// ---------------------------------------------------------------------------------------------------------

struct PlyProperty {
  std::string name;
  Scalar type = Scalar::Float32;  // item type for lists
  bool is_list = false;
  Scalar count_type = Scalar::UInt8;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> props;
};

class PlyReader {
 public:
  PlyReader(const std::string& path, const std::string& data) : r_(path, data) {}

  RawMesh read() {
    read_header();
    RawMesh m;
    bool have_vertex = false, have_face = false;
    for (const PlyElement& e : elements_) {
      if (e.name == "vertex" || e.name == "face") {
        bool& seen = e.name == "vertex" ? have_vertex : have_face;
        if (seen) r_.fail("corrupt header: two '" + e.name + "' elements");
        seen = true;
      }
      if (e.count == 0 || e.props.empty()) continue;  // nothing stored
      // Fail fast on counts the rest of the file cannot hold, before allocating anything.
      std::uint64_t min_record = 0;
      for (const PlyProperty& p : e.props)
        min_record += binary_ ? scalar_size(p.is_list ? p.count_type : p.type) : 1;
      if (e.count > r_.remaining() / min_record)
        r_.fail("truncated or corrupt: the header declares " + std::to_string(e.count) + " " + e.name +
                " elements, but only " + std::to_string(r_.remaining()) + " bytes of data follow");
      if (e.name == "vertex")
        read_vertices(e, m);
      else if (e.name == "face")
        read_faces(e, m);
      else
        skip_element(e);
    }
    r_.where = {};
    if (!have_vertex) r_.fail("no 'vertex' element in the PLY header");
    m.header_text = header_text_;
    return m;
  }

 private:
  void read_header() {
    if (trim(r_.line()) != "ply") r_.fail("not a PLY file (the first line is not 'ply')");
    bool have_format = false;
    for (;;) {
      if (r_.at_end()) r_.fail("corrupt: the PLY header has no end_header line");
      const std::string_view l = r_.line();
      const auto t = split(l);
      if (t.empty()) continue;
      if (t[0] == "end_header") break;
      if (t[0] == "comment" || t[0] == "obj_info") {
        header_text_.append(l).push_back('\n');
        continue;
      }
      if (t[0] == "format") {
        if (t.size() < 2) r_.fail("corrupt PLY header line " + quote(l));
        if (t[1] == "ascii") {
          binary_ = false;
        } else if (t[1] == "binary_little_endian") {
          binary_ = true;
          big_endian_ = false;
        } else if (t[1] == "binary_big_endian") {
          binary_ = true;
          big_endian_ = true;
        } else {
          r_.fail("unknown PLY format " + quote(t[1]));
        }
        have_format = true;
      } else if (t[0] == "element") {
        PlyElement e;
        if (t.size() != 3 || !parse_count(t[2], e.count)) r_.fail("corrupt PLY header line " + quote(l));
        e.name = std::string(t[1]);
        elements_.push_back(std::move(e));
      } else if (t[0] == "property") {
        if (elements_.empty()) r_.fail("corrupt PLY header: property before any element");
        PlyProperty p;
        if (t.size() == 5 && t[1] == "list") {
          p.is_list = true;
          if (!ply_scalar(t[2], p.count_type) || !is_integer(p.count_type) || !ply_scalar(t[3], p.type))
            r_.fail("unsupported PLY list type in " + quote(l));
          p.name = std::string(t[4]);
        } else if (t.size() == 3) {
          if (!ply_scalar(t[1], p.type)) r_.fail("unknown PLY property type " + quote(t[1]));
          p.name = std::string(t[2]);
        } else {
          r_.fail("corrupt PLY header line " + quote(l));
        }
        for (const PlyProperty& q : elements_.back().props)
          if (q.name == p.name)
            r_.fail("corrupt PLY header: property '" + p.name + "' twice in element " +
                    elements_.back().name);
        elements_.back().props.push_back(std::move(p));
      } else {
        r_.fail("corrupt PLY header line " + quote(l));
      }
    }
    if (!have_format) r_.fail("corrupt PLY header: no format line");
  }

  double value(Scalar t) { return r_.value(t, binary_, big_endian_); }

  //! Reads a list length and checks that the file can hold that many items.
  std::uint64_t list_count(const PlyProperty& p) {
    const double c = value(p.count_type);
    if (c < 0) r_.fail("corrupt: negative list length");
    const auto n = static_cast<std::uint64_t>(c);
    const std::uint64_t need = binary_ ? checked_mul(r_, n, scalar_size(p.type)) : n;
    if (need > r_.remaining())
      r_.fail("truncated or corrupt: a list of " + std::to_string(n) + " items does not fit in the " +
              std::to_string(r_.remaining()) + " bytes left");
    return n;
  }

  void skip_list(const PlyProperty& p) {
    const std::uint64_t n = list_count(p);
    if (binary_) {
      r_.bytes(n * scalar_size(p.type));
    } else {
      for (std::uint64_t k = 0; k < n; ++k) value(p.type);
    }
  }

  void skip_element(const PlyElement& e) {
    const bool fixed =
        std::none_of(e.props.begin(), e.props.end(), [](const PlyProperty& p) { return p.is_list; });
    r_.where = {e.name.c_str(), 0, nullptr};
    if (binary_ && fixed) {
      std::uint64_t record = 0;
      for (const PlyProperty& p : e.props) record += scalar_size(p.type);
      r_.bytes(checked_mul(r_, e.count, record));
      return;
    }
    for (std::uint64_t i = 0; i < e.count; ++i) {
      r_.where.index = i;
      for (const PlyProperty& p : e.props) {
        r_.where.property = &p.name;
        if (p.is_list)
          skip_list(p);
        else
          value(p.type);
      }
    }
  }

  void read_vertices(const PlyElement& e, RawMesh& m) {
    auto find = [&](const char* n) -> int {
      for (std::size_t i = 0; i < e.props.size(); ++i)
        if (!e.props[i].is_list && e.props[i].name == n) return int(i);
      return -1;
    };
    const int ix = find("x"), iy = find("y"), iz = find("z");
    if (ix < 0 || iy < 0 || iz < 0) r_.fail("the PLY vertex element has no scalar x, y and z properties");
    const int inx = find("nx"), iny = find("ny"), inz = find("nz");
    const bool normals = inx >= 0 && iny >= 0 && inz >= 0;

    // slot: 0..2 coordinates, 3..5 normal, 6 + k property k, -1 skipped.
    std::vector<int> slot(e.props.size(), -1);
    slot[ix] = 0;
    slot[iy] = 1;
    slot[iz] = 2;
    if (normals) {
      slot[inx] = 3;
      slot[iny] = 4;
      slot[inz] = 5;
    }
    std::set<std::string> taken = reserved_names();
    if (normals) taken.insert("normal_out");
    for (std::size_t i = 0; i < e.props.size(); ++i) {
      const PlyProperty& p = e.props[i];
      if (slot[i] >= 0 || p.is_list || !taken.insert(p.name).second) continue;
      slot[i] = 6 + int(m.properties.size());
      m.properties.push_back({p.name, kind_of(p.type), {}});
      m.properties.back().values.reserve(e.count);
    }
    m.points.reserve(e.count);
    if (normals) m.normals.reserve(e.count);

    r_.where = {"vertex", 0, nullptr};
    double c[6] = {0, 0, 0, 0, 0, 0};
    for (std::uint64_t v = 0; v < e.count; ++v) {
      r_.where.index = v;
      for (std::size_t i = 0; i < e.props.size(); ++i) {
        const PlyProperty& p = e.props[i];
        r_.where.property = &p.name;
        if (p.is_list) {
          skip_list(p);
          continue;
        }
        const double x = value(p.type);
        const int s = slot[i];
        if (s >= 6)
          m.properties[std::size_t(s - 6)].values.push_back(x);
        else if (s >= 0)
          c[s] = x;
      }
      m.points.emplace_back(c[0], c[1], c[2]);
      if (normals) m.normals.emplace_back(c[3], c[4], c[5]);
    }
    r_.where = {};
  }

  void read_faces(const PlyElement& e, RawMesh& m) {
    int idx = -1;
    for (std::size_t i = 0; i < e.props.size() && idx < 0; ++i)
      if (e.props[i].is_list && (e.props[i].name == "vertex_indices" || e.props[i].name == "vertex_index"))
        idx = int(i);
    if (idx < 0) r_.fail("the PLY face element has no vertex_indices list");
    m.polygons.reserve(e.count);
    r_.where = {"face", 0, nullptr};
    for (std::uint64_t f = 0; f < e.count; ++f) {
      r_.where.index = f;
      for (std::size_t i = 0; i < e.props.size(); ++i) {
        const PlyProperty& p = e.props[i];
        r_.where.property = &p.name;
        if (int(i) != idx) {
          if (p.is_list)
            skip_list(p);
          else
            value(p.type);
          continue;
        }
        const std::uint64_t n = list_count(p);
        Polygon poly(n);
        for (std::uint64_t k = 0; k < n; ++k) {
          const double x = value(p.type);
          if (x != std::floor(x)) r_.fail("corrupt: vertex index " + num(x) + " is not an integer");
          if (x < 0) r_.invalid("vertex index " + num(x) + " out of range");
          poly[k] = to_index(x);
        }
        m.polygons.push_back(std::move(poly));
      }
    }
    r_.where = {};
  }

  Reader r_;
  bool binary_ = false;
  bool big_endian_ = false;
  std::vector<PlyElement> elements_;

 public:
  std::string header_text_;
};

// ---------------------------------------------------------------------------------------------------------
// Legacy VTK polydata (classic and 5.1 cell layouts, ASCII and big-endian BINARY)
// ---------------------------------------------------------------------------------------------------------

//! VTK's escaping of array names: '%' and characters that are not printable ASCII as "%XX".
std::string vtk_encode_name(const std::string& s) {
  std::string out;
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (u <= 0x20 || u >= 0x7f || c == '%' || c == '"') {
      char buf[4];
      std::snprintf(buf, sizeof buf, "%%%02X", unsigned(u));
      out += buf;
    } else {
      out += c;
    }
  }
  return out;
}

//! "%20" style escapes of VTK array names.
std::string vtk_decode_name(std::string_view s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out += char(std::stoi(std::string(s.substr(i + 1, 2)), nullptr, 16));
      i += 2;
    } else {
      out += s[i];
    }
  }
  return out;
}

class VtkReader {
 public:
  VtkReader(const std::string& path, const std::string& data) : r_(path, data) {}

  RawMesh read() {
    const std::string_view first = r_.line();
    if (first.size() < 22 || !iequals(first.substr(0, 22), "# vtk DataFile Version"))
      r_.fail("not a legacy VTK file (the first line is not '# vtk DataFile Version ...')");
    const std::string title(r_.line());
    const std::string_view enc = trim(r_.line());
    if (iequals(enc, "BINARY"))
      binary_ = true;
    else if (!iequals(enc, "ASCII"))
      r_.fail("corrupt: expected ASCII or BINARY on line 3, found " + quote(enc));

    std::vector<std::string_view> t;
    if (!next_line(t) || !iequals(t[0], "DATASET")) r_.fail("corrupt: no DATASET line");
    if (t.size() < 2 || !iequals(t[1], "POLYDATA"))
      r_.fail("unsupported VTK dataset " + quote(t.size() < 2 ? "" : t[1]) + " (only POLYDATA meshes)");

    RawMesh m;
    bool have_points = false;
    std::set<std::string> taken = reserved_names();
    taken.insert("normal_out");
    enum class Section { None, Point, Cell } section = Section::None;
    std::uint64_t section_count = 0;

    while (next_line(t)) {
      const std::string key = lower(t[0]);
      if (key == "points") {
        need(t, 3);
        if (have_points) r_.fail("corrupt: two POINTS sections");
        const std::uint64_t n = count(t[1]);
        std::vector<double> xyz;
        read_array(t[2], checked_mul(r_, n, 3), &xyz, "POINTS");
        m.points.reserve(n);
        for (std::uint64_t i = 0; i < n; ++i)
          m.points.emplace_back(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
        have_points = true;
      } else if (key == "vertices" || key == "lines" || key == "polygons" || key == "triangle_strips") {
        need(t, 3);
        std::vector<std::size_t> offsets, conn;
        read_cells(t, offsets, conn);
        if (key == "polygons") {
          for (std::size_t c = 0; c + 1 < offsets.size(); ++c)
            m.polygons.emplace_back(conn.begin() + std::ptrdiff_t(offsets[c]),
                                    conn.begin() + std::ptrdiff_t(offsets[c + 1]));
        } else if (key == "triangle_strips") {
          for (std::size_t c = 0; c + 1 < offsets.size(); ++c)
            for (std::size_t k = offsets[c]; k + 2 < offsets[c + 1]; ++k) {
              const bool even = (k - offsets[c]) % 2 == 0;
              Polygon tri = {conn[even ? k : k + 1], conn[even ? k + 1 : k], conn[k + 2]};
              if (tri[0] != tri[1] && tri[1] != tri[2] && tri[0] != tri[2])
                m.polygons.push_back(std::move(tri));
            }
        }
      } else if (key == "point_data" || key == "cell_data") {
        need(t, 2);
        section_count = count(t[1]);
        section = key == "point_data" ? Section::Point : Section::Cell;
        if (section == Section::Point && (!have_points || section_count != m.points.size()))
          r_.fail("corrupt: POINT_DATA " + std::to_string(section_count) + " does not match POINTS " +
                  std::to_string(m.points.size()));
      } else if (key == "field") {
        need(t, 3);
        const std::uint64_t arrays = count(t[2]);
        for (std::uint64_t a = 0; a < arrays; ++a) {
          std::vector<std::string_view> h;
          if (!next_line(h)) r_.fail("truncated: FIELD " + std::string(t[1]) + " ends early");
          if (iequals(h[0], "NULL_ARRAY")) continue;
          need(h, 4);
          const std::uint64_t comps = count(h[1]), tuples = count(h[2]);
          const bool keep = section == Section::Point && comps == 1 && tuples == section_count;
          std::vector<double> values;
          const std::string name = vtk_decode_name(h[0]);
          const bool import = keep && taken.insert(name).second;
          read_array(h[3], checked_mul(r_, comps, tuples), import ? &values : nullptr, "FIELD array " + name);
          if (import) m.properties.push_back({name, kind_of(scalar_of(h[3])), std::move(values)});
        }
      } else if (key == "scalars" || key == "vectors" || key == "normals" || key == "texture_coordinates" ||
                 key == "tensors" || key == "tensors6" || key == "global_ids" || key == "pedigree_ids" ||
                 key == "edge_flags" || key == "color_scalars" || key == "lookup_table") {
        if (section == Section::None)
          r_.fail("corrupt: " + std::string(t[0]) + " before POINT_DATA or CELL_DATA");
        const bool point = section == Section::Point;
        const std::uint64_t n = section_count;
        if (key == "scalars") {
          need(t, 3);
          const std::uint64_t comps = t.size() > 3 ? count(t[3]) : 1;
          if (r_.next_is("LOOKUP_TABLE")) {
            r_.skip_space();
            r_.line();
          }
          const std::string name = vtk_decode_name(t[1]);
          const bool import = point && comps == 1 && taken.insert(name).second;
          std::vector<double> values;
          read_array(t[2], checked_mul(r_, n, comps), import ? &values : nullptr, "SCALARS " + name);
          if (import) m.properties.push_back({name, kind_of(scalar_of(t[2])), std::move(values)});
        } else if (key == "normals") {
          need(t, 3);
          const bool import = point && m.normals.empty();
          std::vector<double> values;
          read_array(t[2], checked_mul(r_, n, 3), import ? &values : nullptr, "NORMALS");
          if (import)
            for (std::uint64_t i = 0; i < n; ++i)
              m.normals.emplace_back(values[3 * i], values[3 * i + 1], values[3 * i + 2]);
        } else if (key == "vectors" || key == "tensors" || key == "tensors6") {
          need(t, 3);
          const std::uint64_t comps = key == "vectors" ? 3 : key == "tensors" ? 9 : 6;
          read_array(t[2], checked_mul(r_, n, comps), nullptr, std::string(t[0]));
        } else if (key == "texture_coordinates") {
          need(t, 4);
          read_array(t[3], checked_mul(r_, n, count(t[2])), nullptr, "TEXTURE_COORDINATES");
        } else if (key == "global_ids" || key == "pedigree_ids" || key == "edge_flags") {
          need(t, 3);
          read_array(t[2], n, nullptr, std::string(t[0]));
        } else if (key == "color_scalars") {  // unsigned char in binary, float in ASCII
          need(t, 3);
          read_array(binary_ ? "unsigned_char" : "float", checked_mul(r_, n, count(t[2])), nullptr,
                     "COLOR_SCALARS");
        } else {  // lookup_table name size: 4 components
          need(t, 3);
          read_array(binary_ ? "unsigned_char" : "float", checked_mul(r_, count(t[2]), 4), nullptr,
                     "LOOKUP_TABLE");
        }
      } else {
        r_.fail("corrupt: unknown VTK keyword " + quote(t[0]));
      }
    }
    if (!have_points) r_.fail("no POINTS section");
    m.header_text = title;
    return m;
  }

 private:
  //! Next non-empty header line, split; METADATA blocks (VTK 5.1, up to an empty line) are skipped.
  bool next_line(std::vector<std::string_view>& t) {
    for (;;) {
      r_.skip_space();
      if (r_.at_end()) return false;
      t = split(r_.line());
      if (t.empty()) continue;
      if (!iequals(t[0], "METADATA")) return true;
      while (!r_.at_end() && !trim(r_.line()).empty()) {
      }
    }
  }

  void need(const std::vector<std::string_view>& t, std::size_t n) const {
    if (t.size() < n) r_.fail("corrupt VTK line starting with " + quote(t[0]));
  }

  std::uint64_t count(std::string_view s) const {
    std::uint64_t n;
    if (!parse_count(s, n)) r_.fail("corrupt: " + quote(s) + " is not a count");
    return n;
  }

  Scalar scalar_of(std::string_view type) const {
    Scalar s;
    if (!vtk_scalar(type, s)) r_.fail("unsupported VTK data type " + quote(type));
    return s;
  }

  //! Reads (out != nullptr) or skips `n` values of a VTK type, checking first that the file can hold them.
  void read_array(std::string_view type, std::uint64_t n, std::vector<double>* out, const std::string& what) {
    const Scalar s = scalar_of(type);
    const std::uint64_t bytes = !binary_           ? n
                                : s == Scalar::Bit ? (n + 7) / 8
                                                   : checked_mul(r_, n, scalar_size(s));
    if (bytes > r_.remaining())
      r_.fail("truncated or corrupt: " + what + " declares " + std::to_string(n) + " values, but only " +
              std::to_string(r_.remaining()) + " bytes follow");
    if (out) out->reserve(n);
    if (binary_) {
      const unsigned char* p = r_.bytes(bytes);
      if (!out) return;
      if (s == Scalar::Bit) {
        for (std::uint64_t i = 0; i < n; ++i) out->push_back((p[i / 8] >> (7 - i % 8)) & 1);
        return;
      }
      const std::size_t size = scalar_size(s);
      for (std::uint64_t i = 0; i < n; ++i) out->push_back(decode(p + i * size, s, true));
      return;
    }
    for (std::uint64_t i = 0; i < n; ++i) {
      const double v = r_.value(s, false, false);
      if (out) out->push_back(v);
    }
  }

  //! Cell indices as offsets (#cells + 1) into a connectivity array, from either layout.
  void read_cells(const std::vector<std::string_view>& t, std::vector<std::size_t>& offsets,
                  std::vector<std::size_t>& conn) {
    const std::uint64_t a = count(t[1]), b = count(t[2]);
    const std::string what(t[0]);
    auto to_indices = [&](const std::vector<double>& v, std::vector<std::size_t>& out) {
      out.reserve(v.size());
      for (const double x : v) {
        if (x < 0) r_.invalid(what + ": negative index " + num(x));
        out.push_back(to_index(x));
      }
    };
    if (r_.next_is("OFFSETS")) {  // VTK 5.1: "KEY #offsets #connectivity", then two arrays
      std::vector<std::string_view> h;
      std::vector<double> off, con;
      if (!next_line(h) || h.size() < 2) r_.fail("corrupt " + what + " OFFSETS line");
      read_array(h[1], a, &off, what + " OFFSETS");
      if (!next_line(h) || h.size() < 2 || !iequals(h[0], "CONNECTIVITY"))
        r_.fail("corrupt: " + what + " has OFFSETS but no CONNECTIVITY");
      read_array(h[1], b, &con, what + " CONNECTIVITY");
      if (off.empty()) {
        if (!con.empty()) r_.fail("corrupt: " + what + " has connectivity but no offsets");
        return;
      }
      if (off.front() != 0 || off.back() != double(b))
        r_.fail("corrupt: " + what + " offsets do not span the connectivity array");
      for (std::size_t i = 1; i < off.size(); ++i)
        if (off[i] < off[i - 1])
          r_.fail("corrupt: " + what + " offsets decrease at cell " + std::to_string(i - 1));
      to_indices(off, offsets);
      to_indices(con, conn);
      return;
    }
    // Classic layout: "KEY #cells #ints", then for each cell its size and its point indices.
    std::vector<double> v;
    read_array("int", b, &v, what);
    if (a > v.size())
      r_.fail("corrupt: " + what + " declares " + std::to_string(a) + " cells in " +
              std::to_string(v.size()) + " integers");
    offsets.reserve(a + 1);
    conn.reserve(v.size() - a);
    offsets.push_back(0);
    std::size_t pos = 0;
    for (std::uint64_t c = 0; c < a; ++c) {
      if (pos >= v.size() || v[pos] < 0 || v[pos] > double(v.size() - pos - 1))
        r_.fail("corrupt: " + what + " cell " + std::to_string(c) + " runs past the end of its list");
      const auto k = static_cast<std::size_t>(v[pos++]);
      for (std::size_t j = 0; j < k; ++j) {
        if (v[pos] < 0) r_.invalid(what + ": negative index " + num(v[pos]));
        conn.push_back(to_index(v[pos++]));
      }
      offsets.push_back(conn.size());
    }
    if (pos != v.size())
      r_.fail("corrupt: " + what + " size " + std::to_string(b) + " does not match its cells");
  }

  Reader r_;
  bool binary_ = false;
};

// ---------------------------------------------------------------------------------------------------------
// OFF (ASCII) and OBJ
// ---------------------------------------------------------------------------------------------------------

//! Tokens of a line, with a '#' comment removed.
std::vector<std::string_view> tokens_without_comment(std::string_view l) {
  const auto hash = l.find('#');
  return split(hash == std::string_view::npos ? l : l.substr(0, hash));
}

//! Next line with at least one token (comments removed), false at the end of the file.
bool next_tokens(Reader& r, std::vector<std::string_view>& t) {
  while (!r.at_end()) {
    t = tokens_without_comment(r.line());
    if (!t.empty()) return true;
  }
  return false;
}

double number(const Reader& r, std::string_view tok) {
  double v;
  if (!parse_double(tok, v)) r.fail("corrupt: " + quote(tok) + " is not a number");
  return v;
}

//! Reads ASCII [ST][C][N]OFF (extra per-vertex and per-face values, such as colours, are ignored).
RawMesh read_off(const std::string& path, const std::string& data) {
  Reader r(path, data);
  RawMesh m;
  std::vector<std::string_view> t;
  if (!next_tokens(r, t)) r.fail("empty OFF file");
  const std::string_view kw = t[0];
  if (kw.size() < 3 || kw.substr(kw.size() - 3) != "OFF") r.fail("not an OFF file (no OFF keyword)");
  const std::string_view prefix = kw.substr(0, kw.size() - 3);
  if (prefix.find_first_not_of("STCN") != std::string_view::npos)
    r.fail("unsupported OFF variant " + quote(kw) + " (ASCII [ST][C][N]OFF only)");
  std::size_t next = 1;
  if (t.size() > 1 && t[1] == "BINARY") r.fail("binary OFF is not supported (ASCII OFF only)");
  std::uint64_t counts[3] = {0, 0, 0};
  for (int c = 0; c < 3; ++c) {
    if (next >= t.size()) {
      if (!next_tokens(r, t)) r.fail("truncated: the OFF header has no vertex and face counts");
      next = 0;
    }
    if (!parse_count(t[next++], counts[c])) r.fail("corrupt OFF counts " + quote(t[next - 1]));
    if (c == 1 && next >= t.size()) break;  // edge count is often omitted
  }
  const std::uint64_t nv = counts[0], nf = counts[1];
  if (nv > r.remaining() || nf > r.remaining())
    r.fail("truncated or corrupt: the header declares " + std::to_string(nv) + " vertices and " +
           std::to_string(nf) + " faces, but only " + std::to_string(r.remaining()) + " bytes follow");
  m.points.reserve(nv);
  r.where = {"vertex", 0, nullptr};
  for (std::uint64_t i = 0; i < nv; ++i) {
    r.where.index = i;
    if (!next_tokens(r, t)) r.fail("truncated: unexpected end of file");
    if (t.size() < 3) r.fail("corrupt: a vertex needs three coordinates");
    m.points.emplace_back(number(r, t[0]), number(r, t[1]), number(r, t[2]));
  }
  m.polygons.reserve(nf);
  r.where = {"face", 0, nullptr};
  for (std::uint64_t f = 0; f < nf; ++f) {
    r.where.index = f;
    if (!next_tokens(r, t)) r.fail("truncated: unexpected end of file");
    std::uint64_t k;
    if (!parse_count(t[0], k)) r.fail("corrupt: " + quote(t[0]) + " is not a vertex count");
    // k ≥ size, not k + 1 > size: a count of 2^64 − 1 wraps k + 1 to 0 (fuzz_off finding, issue 17).
    if (k >= t.size()) r.fail("corrupt: the face lists fewer than " + std::to_string(k) + " vertices");
    Polygon poly(k);
    for (std::uint64_t j = 0; j < k; ++j) {
      const double x = number(r, t[1 + j]);
      if (x != std::floor(x)) r.fail("corrupt: vertex index " + quote(t[1 + j]) + " is not an integer");
      if (x < 0) r.invalid("vertex index " + std::string(t[1 + j]) + " out of range");
      poly[j] = to_index(x);
    }
    m.polygons.push_back(std::move(poly));
  }
  return m;
}

RawMesh read_obj(const std::string& path, const std::string& data) {
  Reader r(path, data);
  RawMesh m;
  std::vector<std::string_view> t;
  std::uint64_t line_no = 0;
  r.where.element = "line";
  while (!r.at_end()) {
    t = tokens_without_comment(r.line());
    r.where.index = ++line_no;
    if (t.empty()) continue;
    if (t[0] == "v") {
      if (t.size() < 4) r.fail("corrupt: a vertex needs three coordinates");
      m.points.emplace_back(number(r, t[1]), number(r, t[2]), number(r, t[3]));
    } else if (t[0] == "f") {
      Polygon poly;
      for (std::size_t j = 1; j < t.size(); ++j) {
        const std::string_view v = t[j].substr(0, t[j].find('/'));
        long long i = 0;
        const auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), i);
        if (ec != std::errc() || p != v.data() + v.size() || i == 0)
          r.fail("corrupt: " + quote(t[j]) + " is not a vertex reference");
        // Negative references count back from the last vertex defined so far.
        const long long resolved = i > 0 ? i - 1 : static_cast<long long>(m.points.size()) + i;
        if (resolved < 0)
          r.invalid("vertex reference " + std::string(v) + " out of range (" +
                    std::to_string(m.points.size()) + " vertices so far)");
        poly.push_back(static_cast<std::size_t>(resolved));
      }
      m.polygons.push_back(std::move(poly));
    }
    // vt, vn, g, o, s, usemtl, mtllib, l, p...: not geometry of a surface mesh, ignored.
  }
  return m;
}

// ---------------------------------------------------------------------------------------------------------
// From a polygon soup to a Surface_mesh
// ---------------------------------------------------------------------------------------------------------

[[noreturn]] void invalid(const std::string& path, const std::string& what) {
  throw InvalidInput(path + ": " + what);
}

void check_points_and_faces(const std::string& path, const RawMesh& m) {
  if (m.polygons.empty())
    invalid(path, "no faces (" + std::to_string(m.points.size()) + " vertices): not a surface mesh");
  for (std::size_t i = 0; i < m.points.size(); ++i) {
    const Point3& p = m.points[i];
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z()))
      invalid(path, "vertex " + std::to_string(i) + " has a non-finite coordinate");
  }
  const std::size_t n = m.points.size();
  for (std::size_t f = 0; f < m.polygons.size(); ++f) {
    const Polygon& poly = m.polygons[f];
    for (const std::size_t v : poly)
      if (v >= n)
        invalid(path, "face " + std::to_string(f) + ": vertex index " +
                          (v == std::numeric_limits<std::size_t>::max() ? std::string("(huge)")
                                                                        : std::to_string(v)) +
                          " out of range (" + std::to_string(n) + " vertices)");
  }
}

//! What the manifold test found besides its verdict.
struct ManifoldStats {
  std::int64_t border_edges = 0;  //!< undirected edges with one face
};

//! "" when the soup is an oriented 2-manifold as given (every face ≥ 3 distinct vertices, every edge in at
//! most two faces that run along it in opposite directions, every vertex a single fan); else the first
//! offending element, in words. O(Σ face sizes · log) whatever the valences.
std::string manifold_problem(const std::vector<Polygon>& polygons, std::size_t n,
                             ManifoldStats* stats = nullptr) {
  if (n >= (std::size_t(1) << 32) || polygons.size() >= (std::size_t(1) << 32))
    return "too many vertices or faces";
  struct HalfEdge {
    std::uint64_t key;  // min << 32 | max
    std::uint32_t face;
    bool forward;  // runs from min to max
  };
  std::vector<HalfEdge> edges;
  std::vector<std::uint32_t> degree(n, 0);
  std::size_t total = 0;
  std::vector<std::size_t> sorted;
  for (std::size_t f = 0; f < polygons.size(); ++f) {
    const Polygon& p = polygons[f];
    if (p.size() < 3) return "face " + std::to_string(f) + " has fewer than 3 vertices";
    total += p.size();
    if (p.size() <= 8) {
      for (std::size_t i = 0; i < p.size(); ++i)
        for (std::size_t j = i + 1; j < p.size(); ++j)
          if (p[i] == p[j])
            return "face " + std::to_string(f) + " uses vertex " + std::to_string(p[i]) + " twice";
    } else {
      sorted.assign(p.begin(), p.end());
      std::sort(sorted.begin(), sorted.end());
      const auto d = std::adjacent_find(sorted.begin(), sorted.end());
      if (d != sorted.end())
        return "face " + std::to_string(f) + " uses vertex " + std::to_string(*d) + " twice";
    }
  }
  edges.reserve(total);
  for (std::size_t f = 0; f < polygons.size(); ++f) {
    const Polygon& p = polygons[f];
    for (std::size_t i = 0; i < p.size(); ++i) {
      const std::uint64_t a = p[i], b = p[(i + 1) % p.size()];
      edges.push_back({std::min(a, b) << 32 | std::max(a, b), std::uint32_t(f), a < b});
      ++degree[a];
    }
  }
  std::sort(edges.begin(), edges.end(), [](const HalfEdge& x, const HalfEdge& y) {
    return x.key != y.key ? x.key < y.key : x.face < y.face;
  });
  std::int64_t border = 0;
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i;
    while (j < edges.size() && edges[j].key == edges[i].key) ++j;
    auto edge = [&] {
      return "(" + std::to_string(edges[i].key >> 32) + ", " + std::to_string(edges[i].key & 0xffffffffu) +
             ")";
    };
    if (j - i > 2)
      return "non-manifold edge " + edge() + ": shared by " + std::to_string(j - i) + " faces (" +
             std::to_string(edges[i].face) + ", " + std::to_string(edges[i + 1].face) + ", " +
             std::to_string(edges[i + 2].face) + ")";
    if (j - i == 2 && edges[i].forward == edges[i + 1].forward)
      return "faces " + std::to_string(edges[i].face) + " and " + std::to_string(edges[i + 1].face) +
             " run along edge " + edge() + " in the same direction (inconsistent orientation)";
    if (j - i == 1) ++border;
    i = j;
  }
  if (stats) stats->border_edges = border;
  // Each vertex: its link (prev → next of every incident face) must be a single path or cycle. Directed edges
  // are unique now, so within one vertex's link every "from" and every "to" occurs once: the link is a
  // disjoint union of paths and cycles. Sorted by "from", a walk from a path start (a "from" that is no
  // "to") counts the faces of one fan in O(d log d).
  std::vector<std::size_t> start(n + 1, 0);
  for (std::size_t v = 0; v < n; ++v) start[v + 1] = start[v] + degree[v];
  std::vector<std::array<std::size_t, 2>> link(total);
  std::vector<std::size_t> fill(start.begin(), start.end() - 1);
  for (const Polygon& p : polygons)
    for (std::size_t i = 0; i < p.size(); ++i)
      link[fill[p[i]]++] = {p[(i + p.size() - 1) % p.size()], p[(i + 1) % p.size()]};
  std::vector<std::size_t> tos;
  for (std::size_t v = 0; v < n; ++v) {
    const std::size_t b = start[v], e = start[v + 1];
    if (e - b <= 1) continue;
    const auto lb = link.begin() + std::ptrdiff_t(b), le = link.begin() + std::ptrdiff_t(e);
    std::sort(lb, le);  // by "from" (unique), then "to"
    tos.clear();
    for (auto it = lb; it != le; ++it) tos.push_back((*it)[1]);
    std::sort(tos.begin(), tos.end());
    auto find_from = [&](std::size_t from) -> std::size_t {
      const auto it = std::lower_bound(
          lb, le, from, [](const std::array<std::size_t, 2>& l, std::size_t x) { return l[0] < x; });
      return it != le && (*it)[0] == from ? std::size_t(it - link.begin()) : e;
    };
    std::size_t first = b;  // a path starts where no link edge ends
    for (std::size_t k = b; k < e; ++k)
      if (!std::binary_search(tos.begin(), tos.end(), link[k][0])) {
        first = k;
        break;
      }
    std::size_t steps = 1;
    for (std::size_t k = find_from(link[first][1]); k != e && k != first && steps <= e - b;
         k = find_from(link[k][1]))
      ++steps;
    if (steps != e - b)
      return "non-manifold vertex " + std::to_string(v) + ": its " + std::to_string(e - b) +
             " faces form several fans";
  }
  return {};
}

//! The soup must be an oriented 2-manifold as given; throws InvalidInput naming the first offending element.
ManifoldStats check_manifold(const std::string& path, const std::vector<Polygon>& polygons, std::size_t n,
                             const std::string& when = "") {
  ManifoldStats stats;
  const std::string problem = manifold_problem(polygons, n, &stats);
  if (!problem.empty()) invalid(path, when + problem);
  return stats;
}

// ------------------------------------------------------------------------------------------ triangulation

//! Polygons above this size are refused unless they are convex (ear clipping is O(n · reflex vertices)).
constexpr std::size_t kMaxNonConvexPolygon = 4096;

//! Splits a polygon (≥ 4 vertices) into triangles of the same orientation, whatever its coordinates: the
//! plane of projection comes from a scaled Newell normal (no overflow for coordinates up to DBL_MAX, no
//! NaN), every decision after that is an exact 2D orientation predicate on the coordinates as they are.
//! Convex polygons are split as CGAL's triangulate_faces would (quads along the diagonal whose two triangle
//! normals have the larger dot product, ties along 0–2; larger polygons as a fan from their first vertex);
//! others by ear clipping. \return "" on success, else why the polygon cannot be triangulated.
std::string triangulate_polygon(const std::vector<Point3>& pts, const Polygon& poly,
                                std::vector<Polygon>& out) {
  const std::size_t n = poly.size();
  // Scaled coordinates relative to the first vertex: halves first (no overflow in the difference).
  const Point3& o = pts[poly[0]];
  std::vector<Vec3> d(n);
  double m = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const Point3& p = pts[poly[i]];
    d[i] = Vec3(p.x() * 0.5 - o.x() * 0.5, p.y() * 0.5 - o.y() * 0.5, p.z() * 0.5 - o.z() * 0.5);
    m = std::max(m, d[i].cwiseAbs().maxCoeff());
  }
  if (!(m > 0) || !std::isfinite(m)) return "all its vertices coincide";
  for (Vec3& x : d) x /= m;
  Vec3 normal = Vec3::Zero();  // Newell
  for (std::size_t i = 0; i < n; ++i) normal += d[i].cross(d[(i + 1) % n]);
  int axis = 0;
  normal.cwiseAbs().maxCoeff(&axis);
  if (!(std::abs(normal[axis]) > 0) || !normal.allFinite()) return "it has zero area";
  const int ax = (axis + 1) % 3, ay = (axis + 2) % 3;  // (ax, ay, axis) is right-handed
  std::vector<Kernel::Point_2> q(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Point3& p = pts[poly[i]];
    q[i] = Kernel::Point_2(p[ax], p[ay]);
  }
  auto orient = [&](std::size_t a, std::size_t b, std::size_t c) {
    return CGAL::orientation(q[a], q[b], q[c]);
  };
  // Orientation of the projected polygon: at its lexicographically lowest vertex (exact), else Newell's.
  std::size_t low = 0;
  for (std::size_t i = 1; i < n; ++i)
    if (q[i] < q[low]) low = i;
  CGAL::Orientation s = orient((low + n - 1) % n, low, (low + 1) % n);
  if (s == CGAL::COLLINEAR) s = normal[axis] > 0 ? CGAL::LEFT_TURN : CGAL::RIGHT_TURN;

  // Convex: every turn is s and the boundary runs monotonically in x on two chains (so it winds once).
  bool convex = true;
  for (std::size_t i = 0; i < n && convex; ++i) convex = orient(i, (i + 1) % n, (i + 2) % n) == s;
  if (convex) {
    int changes = 0, last = 0;
    for (std::size_t i = 0; i <= n; ++i) {
      const auto& a = q[i % n];
      const auto& b = q[(i + 1) % n];
      const int dir = b.x() > a.x() ? 1 : b.x() < a.x() ? -1 : 0;
      if (dir == 0) continue;
      if (last != 0 && dir != last) ++changes;
      last = dir;
    }
    convex = changes <= 2;  // n transitions around the cycle: a convex polygon turns back in x twice
  }
  if (convex) {
    if (n == 4) {
      // CGAL's rule: the diagonal whose two triangles' normals have the larger dot product.
      auto tri_n = [&](std::size_t a, std::size_t b, std::size_t c) {
        return (d[b] - d[a]).cross(d[c] - d[a]);
      };
      const double p0p2 = tri_n(0, 1, 2).dot(tri_n(2, 3, 0));
      const double p1p3 = tri_n(1, 2, 3).dot(tri_n(3, 0, 1));
      if (p1p3 > p0p2) {
        out.push_back({poly[1], poly[2], poly[3]});
        out.push_back({poly[1], poly[3], poly[0]});
      } else {
        out.push_back({poly[0], poly[1], poly[2]});
        out.push_back({poly[0], poly[2], poly[3]});
      }
      return {};
    }
    for (std::size_t i = 1; i + 1 < n; ++i) out.push_back({poly[0], poly[i], poly[i + 1]});
    return {};
  }
  if (n > kMaxNonConvexPolygon)
    return "a non-convex polygon of " + std::to_string(n) + " vertices (at most " +
           std::to_string(kMaxNonConvexPolygon) + " are triangulated)";

  // Simple? (exact segment tests; O(n²), n ≤ 4096): ear clipping would cut a self-intersecting polygon
  // into overlapping triangles without noticing.
  {
    using Seg = Kernel::Segment_2;
    auto seg = [&](std::size_t i) { return Seg(q[i], q[(i + 1) % n]); };
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 1; j < n; ++j) {
        const bool adjacent = j == i + 1 || (i == 0 && j == n - 1);
        if (!adjacent) {
          if (CGAL::do_intersect(seg(i), seg(j))) return "it is self-intersecting in its plane";
          continue;
        }
        // Adjacent edges meet at their shared vertex only: not folded back onto each other.
        const std::size_t a = j == i + 1 ? i : j, b = (a + 1) % n, c = (a + 2) % n;  // edges a→b, b→c
        if (q[a] == q[b]) return "two consecutive vertices project to one point";
        if (orient(a, b, c) == CGAL::COLLINEAR && q[b] != q[c] &&
            !CGAL::collinear_are_ordered_along_line(q[a], q[b], q[c]))
          return "it folds back onto itself at vertex " + std::to_string(b);
      }
  }

  // Ear clipping on a circular list. Clipping an ear only shrinks the angles at its two neighbours, so a
  // vertex that is strictly convex stays so, and only the vertices that were not strictly convex at the
  // start can lie inside an ear.
  std::vector<std::size_t> prv(n), nxt(n);
  for (std::size_t i = 0; i < n; ++i) {
    prv[i] = (i + n - 1) % n;
    nxt[i] = (i + 1) % n;
  }
  std::vector<char> alive(n, 1), convex_v(n, 0);
  std::vector<std::size_t> reflex;
  for (std::size_t i = 0; i < n; ++i) {
    convex_v[i] = orient(prv[i], i, nxt[i]) == s;
    if (!convex_v[i]) reflex.push_back(i);
  }
  auto in_closed_triangle = [&](std::size_t a, std::size_t b, std::size_t c, std::size_t r) {
    const CGAL::Orientation bad = CGAL::Orientation(-int(s));
    return orient(a, b, r) != bad && orient(b, c, r) != bad && orient(c, a, r) != bad;
  };
  auto is_ear = [&](std::size_t i) {
    if (!convex_v[i]) return false;
    const std::size_t a = prv[i], c = nxt[i];
    for (const std::size_t r : reflex)
      if (alive[r] && !convex_v[r] && r != a && r != c && r != i && in_closed_triangle(a, i, c, r))
        return false;
    return true;
  };
  std::vector<char> ear(n, 0);
  for (std::size_t i = 0; i < n; ++i) ear[i] = is_ear(i);
  std::size_t left = n, cur = 0, since = 0;
  while (left > 3) {
    if (!ear[cur]) {
      cur = nxt[cur];
      if (++since > left) return "it is self-intersecting or degenerate in its plane";
      continue;
    }
    const std::size_t a = prv[cur], c = nxt[cur];
    out.push_back({poly[a], poly[cur], poly[c]});
    alive[cur] = 0;
    nxt[a] = c;
    prv[c] = a;
    --left;
    for (const std::size_t v : {a, c}) convex_v[v] = orient(prv[v], v, nxt[v]) == s;
    for (const std::size_t v : {a, c}) ear[v] = is_ear(v);
    cur = c;
    since = 0;
  }
  out.push_back({poly[prv[cur]], poly[cur], poly[nxt[cur]]});
  return {};
}

//! Every face as triangles (file order; a polygon's triangles in its place). Strict: a polygon that cannot be
//! triangulated is InvalidInput; otherwise it is left out and counted.
std::vector<Polygon> triangulate_all(const std::string& path, const RawMesh& m, bool strict,
                                     MeshReadReport& rep) {
  const bool polygonal =
      std::any_of(m.polygons.begin(), m.polygons.end(), [](const Polygon& p) { return p.size() > 3; });
  if (!polygonal) return m.polygons;
  std::vector<Polygon> tris;
  tris.reserve(m.polygons.size() * 2);
  for (std::size_t f = 0; f < m.polygons.size(); ++f) {
    const Polygon& p = m.polygons[f];
    if (p.size() <= 3) {
      tris.push_back(p);
      continue;
    }
    const std::string why = triangulate_polygon(m.points, p, tris);
    if (why.empty()) {
      ++rep.polygons_triangulated;
      continue;
    }
    if (strict)
      invalid(path, "face " + std::to_string(f) + " (" + std::to_string(p.size()) +
                        " vertices) cannot be triangulated: " + why);
    ++rep.polygons_removed;
  }
  return tris;
}

// ------------------------------------------------------------------------------------------ orientation

//! Signed volume (mm³) of triangles about their area centroid (for a closed surface, the enclosed volume).
double soup_signed_volume(const std::vector<Point3>& pts, const std::vector<Polygon>& tris) {
  auto P = [&](std::size_t i) { return Vec3(pts[i].x(), pts[i].y(), pts[i].z()); };
  Vec3 c = Vec3::Zero();
  double area = 0.0;
  for (const Polygon& t : tris) {
    const Vec3 a = P(t[0]), b = P(t[1]), d = P(t[2]);
    const double w = 0.5 * (b - a).cross(d - a).norm();
    area += w;
    c += w * (a + b + d) / 3.0;
  }
  if (area > 0) c /= area;
  double v6 = 0.0;
  for (const Polygon& t : tris) v6 += (P(t[0]) - c).dot((P(t[1]) - c).cross(P(t[2]) - c));
  return v6 / 6.0;
}

//! An inside-out closed surface (negative enclosed volume) is refused or turned outward, as the options say;
//! a repaired soup (closed or not) is turned outward when its signed volume is negative.
void orient_outward(const std::string& path, std::vector<Polygon>& tris, const std::vector<Point3>& pts,
                    bool closed, bool repaired, const MeshReadOptions& options, MeshReadReport& rep) {
  if (!closed && !repaired) return;
  const double v = soup_signed_volume(pts, tris);
  rep.signed_volume_mm3 = v;
  if (!(v < 0)) return;
  if (options.inverted == MeshReadOptions::Inverted::Refuse)
    invalid(path, std::string(closed ? "closed" : "repaired") +
                      " mesh is inside-out: its faces point inward (signed volume " + num(v) +
                      " mm^3); reorient it or read it with reorientation");
  for (Polygon& t : tris) std::reverse(t.begin(), t.end());
  rep.reoriented = true;
  rep.signed_volume_mm3 = -v;
  rep.notes.push_back(std::string(closed ? "inside-out closed mesh" : "repaired mesh pointing inward") +
                      " (signed volume " + num(v) + " mm^3): every face reversed");
}

// ------------------------------------------------------------------------------------------ building

template <class T>
void attach(const std::string& path, Mesh& mesh, const RawProperty& p,
            const std::vector<std::size_t>& source) {
  auto map = mesh.add_property_map<VertexIndex, T>("v:" + p.name, T()).first;
  for (std::size_t i = 0; i < source.size(); ++i) {
    const double x = p.values[source[i]];
    if constexpr (std::is_same_v<T, std::int32_t>) {
      if (!(x >= -2147483648.0 && x <= 2147483647.0))
        invalid(path, "vertex " + std::to_string(source[i]) + ": value " + num(x) +
                          " of property v:" + p.name + " does not fit in int32");
    }
    map[VertexIndex(static_cast<Mesh::size_type>(i))] = static_cast<T>(x);
  }
}

//! The Surface_mesh of a soup that manifold_problem() accepted (vertex i = point i, face f = triangle f),
//! built directly in its halfedge arrays in O(Σ face sizes · log): CGAL's Euler::add_face searches the
//! halfedges around each vertex, which is quadratic in the valence (97 s for one vertex of valence 200 000).
//! The layout follows add_face: edges numbered in order of first use, an edge's first halfedge running as
//! the face that created it, halfedge(f) ending at the face's first vertex.
Mesh build_surface_mesh(const std::vector<Point3>& points, const std::vector<Polygon>& faces) {
  Mesh mesh;
  std::size_t total = 0;
  for (const Polygon& p : faces) total += p.size();
  // Directed corner edges, grouped by undirected edge (sorted by key, then by first use).
  struct Corner {
    std::uint64_t key;
    std::uint64_t order;  // face-corner position in the input, for first-use numbering
  };
  std::vector<Corner> corners;
  corners.reserve(total);
  std::vector<std::size_t> face_begin(faces.size() + 1, 0);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    const Polygon& p = faces[f];
    face_begin[f + 1] = face_begin[f] + p.size();
    for (std::size_t i = 0; i < p.size(); ++i) {
      const std::uint64_t a = p[i], b = p[(i + 1) % p.size()];
      corners.push_back({std::min(a, b) << 32 | std::max(a, b), face_begin[f] + i});
    }
  }
  std::sort(corners.begin(), corners.end(), [](const Corner& x, const Corner& y) {
    return x.key != y.key ? x.key < y.key : x.order < y.order;
  });
  // Edge number of each undirected edge = rank of its first use; halfedge of each corner.
  std::vector<std::pair<std::uint64_t, std::size_t>> firsts;  // (first use, group start)
  for (std::size_t i = 0; i < corners.size();) {
    std::size_t j = i;
    while (j < corners.size() && corners[j].key == corners[i].key) ++j;
    firsts.emplace_back(corners[i].order, i);
    i = j;
  }
  std::sort(firsts.begin(), firsts.end());
  const std::size_t ne = firsts.size();
  mesh.reserve(Mesh::size_type(points.size()), Mesh::size_type(ne), Mesh::size_type(faces.size()));
  for (const Point3& p : points) mesh.add_vertex(p);
  std::vector<HalfedgeIndex> corner_h(total);  // by input order
  for (std::size_t e = 0; e < ne; ++e) {
    const HalfedgeIndex h = mesh.add_edge();
    const std::size_t g = firsts[e].second;
    corner_h[std::size_t(corners[g].order)] = h;  // the first use runs along h
    if (g + 1 < corners.size() && corners[g + 1].key == corners[g].key)
      corner_h[std::size_t(corners[g + 1].order)] = mesh.opposite(h);
  }
  std::vector<char> has_face(2 * ne, 0);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    const Polygon& p = faces[f];
    const FaceIndex fi = mesh.add_face();
    const std::size_t b = face_begin[f], k = p.size();
    for (std::size_t i = 0; i < k; ++i) {
      const HalfedgeIndex h = corner_h[b + i];
      mesh.set_target(h, VertexIndex(Mesh::size_type(p[(i + 1) % k])));
      mesh.set_face(h, fi);
      mesh.set_next(h, corner_h[b + (i + 1) % k]);
      mesh.set_halfedge(VertexIndex(Mesh::size_type(p[(i + 1) % k])), h);
      has_face[std::size_t(h)] = 1;
    }
    mesh.set_halfedge(fi, corner_h[b + k - 1]);
  }
  // Border halfedges: the opposites of edges with one face. Each border vertex has one outgoing border
  // halfedge (the soup is manifold), which follows the incoming one; halfedge(v) is the incoming one.
  std::vector<HalfedgeIndex> out_border(points.size(), Mesh::null_halfedge());
  std::vector<HalfedgeIndex> border;
  for (std::size_t h = 0; h < 2 * ne; ++h) {
    if (has_face[h]) continue;
    const HalfedgeIndex bh(static_cast<Mesh::size_type>(h));
    const HalfedgeIndex o = mesh.opposite(bh);
    mesh.set_target(bh, mesh.target(mesh.prev(o)));  // the source of its face halfedge
    mesh.set_face(bh, Mesh::null_face());
    out_border[std::size_t(mesh.target(o))] = bh;
    border.push_back(bh);
  }
  for (const HalfedgeIndex bh : border) {
    const VertexIndex t = mesh.target(bh);
    mesh.set_next(bh, out_border[std::size_t(t)]);
    mesh.set_halfedge(t, bh);
  }
  return mesh;
}

//! The Surface_mesh of a soup that is an oriented 2-manifold (vertex i = point i), with the properties of
//! the raw vertex source[i].
Mesh to_mesh(const std::string& path, const std::vector<Point3>& points, const std::vector<Polygon>& tris,
             const RawMesh& m, const std::vector<std::size_t>& source) {
  Mesh mesh = build_surface_mesh(points, tris);
  for (const RawProperty& p : m.properties) {
    if (p.values.size() != m.points.size())
      throw IoError(path + ": property " + p.name + " has " + std::to_string(p.values.size()) +
                    " values for " + std::to_string(m.points.size()) + " vertices");
    switch (p.kind) {
      case PropKind::Float:
        attach<float>(path, mesh, p, source);
        break;
      case PropKind::Double:
        attach<double>(path, mesh, p, source);
        break;
      case PropKind::Int32:
        attach<std::int32_t>(path, mesh, p, source);
        break;
      case PropKind::UInt8:
        attach<std::uint8_t>(path, mesh, p, source);
        break;
      case PropKind::Normal:
        break;
    }
  }
  if (!m.normals.empty()) {
    auto map = mesh.add_property_map<VertexIndex, Vector3>(prop::vertex_normal, Vector3(0, 0, 0)).first;
    for (std::size_t i = 0; i < source.size(); ++i)
      map[VertexIndex(static_cast<Mesh::size_type>(i))] = m.normals[source[i]];
  }
  return mesh;
}

std::vector<std::size_t> identity(std::size_t n) {
  std::vector<std::size_t> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = i;
  return v;
}

//! Strict: the soup must be an oriented 2-manifold as it is (polygons are triangulated).
Mesh build_mesh(const std::string& path, const RawMesh& m, const MeshReadOptions& options,
                MeshReadReport& rep) {
  check_points_and_faces(path, m);
  // check_manifold tests what PMP::is_polygon_soup_a_polygon_mesh does (3× faster, and names the element).
  ManifoldStats stats = check_manifold(path, m.polygons, m.points.size());
  std::vector<Polygon> tris = triangulate_all(path, m, true, rep);
  if (rep.polygons_triangulated > 0)
    stats = check_manifold(path, tris, m.points.size(), "after triangulating its polygons: ");
  orient_outward(path, tris, m.points, stats.border_edges == 0, false, options, rep);
  return to_mesh(path, m.points, tris, m, identity(m.points.size()));
}

//! Counts what orient_polygon_soup does.
struct OrientVisitor : public PMP::Default_orientation_visitor {
  MeshReadReport* rep = nullptr;
  std::vector<std::size_t>* source = nullptr;
  void non_manifold_edge(std::size_t, std::size_t, std::size_t) { ++rep->non_manifold_edges; }
  void non_manifold_vertex(std::size_t, std::size_t) { ++rep->non_manifold_vertices; }
  void duplicated_vertex(std::size_t from, std::size_t to) {
    ++rep->vertices_duplicated;
    if (source->size() <= to) source->resize(to + 1);
    (*source)[to] = (*source)[from];
  }
  void polygon_orientation_reversed(std::size_t) { ++rep->faces_reversed; }
};

//! Repair: faces with a repeated vertex are dropped, polygons triangulated (those that cannot be are
//! dropped), the orientation made consistent and non-manifold vertices duplicated (CGAL orient_polygon_soup;
//! a duplicate carries the properties of its original), then turned outward. A soup that is a mesh already is
//! built as it is.
Mesh build_mesh_repaired(const std::string& path, const RawMesh& raw, const MeshReadOptions& options,
                         MeshReadReport& rep) {
  check_points_and_faces(path, raw);
  RawMesh m;
  m.points = raw.points;
  m.polygons.reserve(raw.polygons.size());
  for (const Polygon& p : raw.polygons) {
    Polygon q = p;
    std::sort(q.begin(), q.end());
    if (p.size() < 3 || std::adjacent_find(q.begin(), q.end()) != q.end()) {
      ++rep.degenerate_faces_removed;
      continue;
    }
    m.polygons.push_back(p);
  }
  std::vector<Polygon> tris = triangulate_all(path, m, false, rep);
  if (tris.empty()) invalid(path, "no faces left after removing degenerate ones");
  ManifoldStats stats;
  const std::string problem = manifold_problem(tris, m.points.size(), &stats);
  std::vector<Point3> points = m.points;
  std::vector<std::size_t> source = identity(points.size());
  if (!problem.empty()) {
    rep.repaired = true;
    rep.notes.push_back("not an oriented 2-manifold as given (" + problem + "): repaired");
    OrientVisitor vis;
    vis.rep = &rep;
    vis.source = &source;
    try {
      PMP::orient_polygon_soup(points, tris, CGAL::parameters::visitor(vis));
    } catch (const CGAL::Failure_exception& e) {
      invalid(path, std::string("cannot repair the faces into a mesh: ") + e.what());
    }
    source.resize(points.size());
    const std::string still = manifold_problem(tris, points.size(), &stats);
    if (!still.empty()) invalid(path, "cannot repair the faces into a mesh: " + still);
  }
  if (rep.degenerate_faces_removed > 0)
    rep.notes.push_back(std::to_string(rep.degenerate_faces_removed) +
                        " faces with a repeated vertex removed");
  if (rep.polygons_removed > 0)
    rep.notes.push_back(std::to_string(rep.polygons_removed) +
                        " polygons that cannot be triangulated removed");
  if (rep.faces_reversed > 0)
    rep.notes.push_back(std::to_string(rep.faces_reversed) + " faces reversed for a consistent orientation");
  if (rep.vertices_duplicated > 0)
    rep.notes.push_back(std::to_string(rep.vertices_duplicated) + " vertices duplicated at " +
                        std::to_string(rep.non_manifold_vertices) + " non-manifold vertices and " +
                        std::to_string(rep.non_manifold_edges) + " non-manifold edges");
  orient_outward(path, tris, points, stats.border_edges == 0, rep.repaired, options, rep);
  return to_mesh(path, points, tris, raw, source);  // the file's properties, by source vertex
}

//! STL: a triangle soup without connectivity; merge, drop degenerate triangles, orient, then build.
Mesh build_mesh_from_stl(const std::string& path, RawMesh& m, const MeshReadOptions& options,
                         MeshReadReport& rep) {
  check_points_and_faces(path, m);
  const std::size_t points_before = m.points.size(), faces_before = m.polygons.size();
  std::vector<std::size_t> unused;
  OrientVisitor vis;
  vis.rep = &rep;
  vis.source = &unused;
  try {
    PMP::repair_polygon_soup(m.points, m.polygons);
    unused = identity(m.points.size());
    PMP::orient_polygon_soup(m.points, m.polygons, CGAL::parameters::visitor(vis));
  } catch (const CGAL::Failure_exception& e) {
    invalid(path, std::string("cannot merge the STL triangles into a mesh: ") + e.what());
  }
  if (m.polygons.empty()) invalid(path, "no faces left after removing degenerate STL triangles");
  rep.repaired = true;
  rep.degenerate_faces_removed = std::int64_t(faces_before - m.polygons.size());
  rep.notes.push_back("STL triangles merged: " + std::to_string(points_before) + " corners into " +
                      std::to_string(m.points.size() - std::size_t(rep.vertices_duplicated)) + " vertices");
  if (rep.degenerate_faces_removed > 0)
    rep.notes.push_back(std::to_string(rep.degenerate_faces_removed) +
                        " degenerate or duplicate STL triangles removed");
  if (rep.faces_reversed > 0)
    rep.notes.push_back(std::to_string(rep.faces_reversed) + " faces reversed for a consistent orientation");
  if (rep.vertices_duplicated > 0)
    rep.notes.push_back(std::to_string(rep.vertices_duplicated) +
                        " vertices duplicated at non-manifold places");
  ManifoldStats stats;
  const std::string problem = manifold_problem(m.polygons, m.points.size(), &stats);
  if (!problem.empty())
    invalid(path, "the STL triangles do not form a surface mesh, even after merging and orienting (" +
                      problem + ")");
  orient_outward(path, m.polygons, m.points, stats.border_edges == 0, false, options, rep);
  return to_mesh(path, m.points, m.polygons, m, identity(m.points.size()));
}

//! STL through CGAL::IO::read_STL, after checking a binary file's size against its triangle count (CGAL
//! reports a too-short binary file, or an ASCII file that fails and is retried as binary, as an empty
//! success).
RawMesh read_stl(const std::string& path, const std::string& data) {
  const std::uint64_t n = data.size() >= 84
                              ? std::uint64_t(decode(reinterpret_cast<const unsigned char*>(data.data()) + 80,
                                                     Scalar::UInt32, false))
                              : 0;
  const bool binary_size = data.size() >= 84 && data.size() == 84 + 50 * n;
  const bool ascii = !binary_size && data.size() >= 5 && data.compare(0, 5, "solid") == 0;
  if (!ascii && !binary_size) {  // binary: 80-byte header, uint32 count, 50 bytes per triangle
    if (data.size() < 84 + 50 * n)
      throw IoError(path + ": truncated binary STL: " + std::to_string(n) + " triangles need " +
                    std::to_string(84 + 50 * n) + " bytes, the file has " + std::to_string(data.size()));
  }
  RawMesh m;
  // As CGAL::IO::read_STL(path, ...) does, on the bytes in memory: binary first, then ASCII.
  bool ok = false;
  {
    std::istringstream is(data, std::ios::in | std::ios::binary);
    CGAL::IO::set_mode(is, CGAL::IO::BINARY);
    ok = CGAL::IO::read_STL(is, m.points, m.polygons, CGAL::parameters::verbose(false));
  }
  if (!ok) {
    m.points.clear();
    m.polygons.clear();
    std::istringstream is(data);
    CGAL::IO::set_mode(is, CGAL::IO::ASCII);
    ok =
        CGAL::IO::read_STL(is, m.points, m.polygons, CGAL::parameters::verbose(false).use_binary_mode(false));
  }
  if (!ok) throw IoError(path + ": corrupt STL file");
  if (ascii && m.polygons.empty() && data.find("facet") != std::string::npos)
    throw IoError(path + ": corrupt ASCII STL file");
  return m;
}

std::string load_file(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw IoError(path + ": no such file");
  if (!fs::is_regular_file(path, ec)) throw IoError(path + ": not a regular file");
  std::ifstream f(path, std::ios::binary);
  if (!f) throw IoError(path + ": cannot open for reading");
  const auto size = fs::file_size(path, ec);
  if (ec) throw IoError(path + ": cannot read the file size: " + ec.message());
  std::string data(size, '\0');
  f.read(data.data(), std::streamsize(size));
  if (std::size_t(f.gcount()) != size) throw IoError(path + ": read error");
  if (trim(data).empty()) throw IoError(path + ": empty file");
  return data;
}

// ---------------------------------------------------------------------------------------------------------
// Coordinate tags (3D Slicer's convention) and input properties named like osteomap's results
// ---------------------------------------------------------------------------------------------------------

//! The '#' comments of a text file (OBJ, OFF), where Slicer puts "SPACE=RAS"; at most 1 MiB of them.
std::string hash_comments(const std::string& data) {
  std::string out;
  std::size_t pos = 0;
  while (pos < data.size() && out.size() < (std::size_t(1) << 20)) {
    const std::size_t h = data.find('#', pos);
    if (h == std::string::npos) break;
    std::size_t e = data.find('\n', h);
    if (e == std::string::npos) e = data.size();
    out.append(data, h, e - h).push_back('\n');
    pos = e;
  }
  return out;
}

//! The header of an STL file: the first line of an ASCII file, the 80-byte header of a binary one.
std::string stl_header(const std::string& data) {
  if (data.compare(0, 5, "solid") == 0) return data.substr(0, std::min(data.find('\n'), std::size_t(1024)));
  return data.substr(0, std::min<std::size_t>(80, data.size()));
}

//! Slicer (vtkMRMLModelStorageNode::GetCoordinateSystemFromFileHeader) looks for "SPACE=RAS", then
//! "SPACE=LPS", anywhere in the header text.
CoordinateSpace space_tag(const std::string& header) {
  if (header.find("SPACE=RAS") != std::string::npos) return CoordinateSpace::Ras;
  if (header.find("SPACE=LPS") != std::string::npos) return CoordinateSpace::Lps;
  return CoordinateSpace::Unknown;
}

//! LPS → RAS: x and y (and the normals' x and y) change sign.
void apply_space(RawMesh& m, const MeshReadOptions& options, MeshReadReport& rep) {
  rep.space_tag = space_tag(m.header_text);
  const CoordinateSpace space = rep.space_tag == CoordinateSpace::Unknown ? options.untagged : rep.space_tag;
  if (rep.space_tag == CoordinateSpace::Unknown)
    rep.notes.push_back(std::string("no SPACE tag in the file: coordinates taken as ") + to_string(space));
  if (space != CoordinateSpace::Lps) return;
  for (Point3& p : m.points) p = Point3(-p.x(), -p.y(), p.z());
  for (Vector3& n : m.normals) n = Vector3(-n.x(), -n.y(), n.z());
  rep.mirrored_from_lps = true;
  rep.notes.push_back("coordinates in LPS: x and y negated to RAS");
}

bool starts_with(const std::string& s, const char* prefix) {
  return s.rfind(prefix, 0) == 0;
}

}  // namespace

bool is_reserved_property_name(const std::string& name) {
  const std::string n = starts_with(name, "v:") ? name.substr(2) : name;
  static const char* const exact[] = {"label",           "component",          "region",
                                      "map_status",      "geom_norm",          "tex_diff",
                                      "normal_out",      "intensity_baseline", "intensity_followup",
                                      "followup_product"};
  static const char* const prefixes[] = {"hu_", "dist_", "voxel_", "followup_", "match_", "tie_"};
  for (const char* e : exact)
    if (n == e) return true;
  for (const char* p : prefixes)
    if (starts_with(n, p)) return true;
  return false;
}

namespace {

void rename_reserved(RawMesh& m, MeshReadReport& rep) {
  std::set<std::string> names;
  for (const RawProperty& p : m.properties) names.insert(p.name);
  for (RawProperty& p : m.properties) {
    if (!is_reserved_property_name(p.name)) continue;
    std::string to = "in_" + p.name;
    while (names.count(to)) to = "in_" + to;
    names.insert(to);
    rep.renamed_properties.emplace_back("v:" + p.name, "v:" + to);
    rep.notes.push_back("input property v:" + p.name + " renamed v:" + to +
                        " (the name of an osteomap result)");
    p.name = to;
  }
}

// ---------------------------------------------------------------------------------------------------------
// Writers
// ---------------------------------------------------------------------------------------------------------

struct Export {
  std::string name;  // with "v:"
  PropKind kind;
};

template <class T>
bool has(const Mesh& mesh, const std::string& name) {
  return mesh.property_map<VertexIndex, T>(name).second;
}

//! \throw IoError (naming `path` when given) when two vertex properties have the same name (Surface_mesh
//! allows it for different value types): the file would hold the name twice and could not be read back.
std::vector<Export> collect_exports(const Mesh& mesh, const std::string& path = "") {
  std::vector<Export> out;
  bool normal = false;
  std::vector<std::string> names = mesh.properties<VertexIndex>();
  std::sort(names.begin(), names.end());
  const auto dup = std::adjacent_find(names.begin(), names.end());
  if (dup != names.end())
    throw IoError((path.empty() ? std::string() : path + ": ") + "two vertex properties are named '" + *dup +
                  "' (of different value types): the file could not be read back");
  for (const std::string& n : names) {
    if (n.size() <= 2 || n.compare(0, 2, "v:") != 0) continue;
    if (n == "v:point" || n == "v:connectivity" || n == "v:removed") continue;
    if (n == prop::vertex_normal) {
      normal = has<Vector3>(mesh, n);
      continue;
    }
    if (has<float>(mesh, n))
      out.push_back({n, PropKind::Float});
    else if (has<double>(mesh, n))
      out.push_back({n, PropKind::Double});
    else if (has<std::int32_t>(mesh, n))
      out.push_back({n, PropKind::Int32});
    else if (has<std::uint8_t>(mesh, n))
      out.push_back({n, PropKind::UInt8});
  }
  if (normal) out.push_back({prop::vertex_normal, PropKind::Normal});
  return out;
}

//! Property names go into space-separated headers: printable ASCII without spaces, not a coordinate name.
void check_writable(const std::string& path, const std::vector<Export>& ex) {
  for (const Export& e : ex) {
    if (e.kind == PropKind::Normal) continue;
    const std::string bare = e.name.substr(2);
    for (const char c : bare)
      if (c <= 0x20 || c >= 0x7f)
        throw IoError(path + ": mesh property '" + e.name +
                      "' cannot be written: its name has a space or a "
                      "non-printable character");
    if (bare == "x" || bare == "y" || bare == "z" || bare == "nx" || bare == "ny" || bare == "nz")
      throw IoError(path + ": mesh property '" + e.name +
                    "' cannot be written: the name is reserved for "
                    "coordinates and normals");
  }
}

template <class T>
void put(std::string& out, T v, bool big_endian) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (host_is_little_endian() == big_endian) std::reverse(b, b + sizeof(T));
  out.append(reinterpret_cast<const char*>(b), sizeof(T));
}

//! Compact vertex numbering (skips removed vertices) and the faces in it.
struct Indexed {
  std::vector<std::uint32_t> index;  // by Vertex_index::idx()
  std::vector<VertexIndex> vertices;
  std::vector<std::vector<std::uint32_t>> faces;
};

Indexed index_mesh(const std::string& path, const Mesh& mesh) {
  if (mesh.number_of_vertices() > std::size_t(std::numeric_limits<std::int32_t>::max()))
    throw IoError(path + ": too many vertices for 32-bit indices");
  Indexed ix;
  ix.index.assign(mesh.num_vertices(), 0);
  ix.vertices.reserve(mesh.number_of_vertices());
  for (const VertexIndex v : mesh.vertices()) {
    ix.index[v.idx()] = std::uint32_t(ix.vertices.size());
    ix.vertices.push_back(v);
  }
  ix.faces.reserve(mesh.number_of_faces());
  for (const FaceIndex f : mesh.faces()) {
    std::vector<std::uint32_t> face;
    for (const VertexIndex v : CGAL::vertices_around_face(mesh.halfedge(f), mesh))
      face.push_back(ix.index[v.idx()]);
    ix.faces.push_back(std::move(face));
  }
  return ix;
}

template <class T>
void put_property(std::string& out, const Mesh& mesh, const Indexed& ix, const std::string& name, bool big) {
  const auto map = mesh.property_map<VertexIndex, T>(name).first;
  for (const VertexIndex v : ix.vertices) put<T>(out, map[v], big);
}

void put_properties(std::string& out, const Mesh& mesh, const Indexed& ix, const Export& e, bool big) {
  switch (e.kind) {
    case PropKind::Float:
      put_property<float>(out, mesh, ix, e.name, big);
      break;
    case PropKind::Double:
      put_property<double>(out, mesh, ix, e.name, big);
      break;
    case PropKind::Int32:
      put_property<std::int32_t>(out, mesh, ix, e.name, big);
      break;
    case PropKind::UInt8:
      put_property<std::uint8_t>(out, mesh, ix, e.name, big);
      break;
    case PropKind::Normal: {
      const auto map = mesh.property_map<VertexIndex, Vector3>(e.name).first;
      for (const VertexIndex v : ix.vertices)
        for (int k = 0; k < 3; ++k) put<float>(out, float(map[v][k]), big);
      break;
    }
  }
}

std::string ply_bytes(const std::string& path, const Mesh& mesh) {
  const std::vector<Export> ex = collect_exports(mesh, path);
  check_writable(path, ex);
  const Indexed ix = index_mesh(path, mesh);
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\ncomment osteomap mesh, coordinates in world mm\ncomment "
       "SPACE=RAS\n"
    << "element vertex " << ix.vertices.size()
    << "\nproperty double x\nproperty double y\nproperty double z\n";
  for (const Export& e : ex) {
    static const char* type[] = {"float", "double", "int", "uchar"};
    if (e.kind == PropKind::Normal)
      h << "property float nx\nproperty float ny\nproperty float nz\n";
    else
      h << "property " << type[int(e.kind)] << " " << e.name.substr(2) << "\n";
  }
  h << "element face " << ix.faces.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
  std::string out = h.str();
  // Vertex records interleave their properties.
  std::vector<std::pair<Export, std::string>> columns;
  for (const Export& e : ex) {
    std::string col;
    put_properties(col, mesh, ix, e, false);
    columns.emplace_back(e, std::move(col));
  }
  std::size_t record = 24;
  for (const auto& c : columns) record += c.second.size() / std::max<std::size_t>(1, ix.vertices.size());
  out.reserve(out.size() + record * ix.vertices.size() + 13 * ix.faces.size());
  for (std::size_t i = 0; i < ix.vertices.size(); ++i) {
    const Point3& p = mesh.point(ix.vertices[i]);
    put<double>(out, p.x(), false);
    put<double>(out, p.y(), false);
    put<double>(out, p.z(), false);
    for (const auto& [e, col] : columns) {
      const std::size_t w = col.size() / ix.vertices.size();
      out.append(col, i * w, w);
    }
  }
  for (std::size_t f = 0; f < ix.faces.size(); ++f) {
    if (ix.faces[f].size() > 255)
      throw IoError(path + ": face " + std::to_string(f) + " has more than 255 vertices");
    out.push_back(char(ix.faces[f].size()));
    for (const std::uint32_t v : ix.faces[f]) put<std::int32_t>(out, std::int32_t(v), false);
  }
  return out;
}

std::string vtk_bytes(const std::string& path, const Mesh& mesh) {
  const std::vector<Export> ex = collect_exports(mesh, path);
  check_writable(path, ex);
  const Indexed ix = index_mesh(path, mesh);
  std::size_t size = 0;
  for (const auto& f : ix.faces) size += f.size() + 1;
  if (size > std::size_t(std::numeric_limits<std::int32_t>::max()))
    throw IoError(path + ": too many faces for a legacy VTK file");
  std::string out =
      "# vtk DataFile Version 4.2\nosteomap mesh, coordinates in world mm, SPACE=RAS\nBINARY\nDATASET "
      "POLYDATA\n";
  out += "POINTS " + std::to_string(ix.vertices.size()) + " double\n";
  for (const VertexIndex v : ix.vertices)
    for (int k = 0; k < 3; ++k) put<double>(out, mesh.point(v)[k], true);
  out += "\nPOLYGONS " + std::to_string(ix.faces.size()) + " " + std::to_string(size) + "\n";
  for (const auto& f : ix.faces) {
    put<std::int32_t>(out, std::int32_t(f.size()), true);
    for (const std::uint32_t v : f) put<std::int32_t>(out, std::int32_t(v), true);
  }
  out += "\n";
  // Every scalar array in one FIELD block (a default vtkPolyDataReader exposes all of them, where it keeps
  // only one SCALARS block), the normals as NORMALS.
  if (!ex.empty()) {
    out += "POINT_DATA " + std::to_string(ix.vertices.size()) + "\n";
    const auto scalars =
        std::count_if(ex.begin(), ex.end(), [](const Export& e) { return e.kind != PropKind::Normal; });
    if (scalars > 0) out += "FIELD FieldData " + std::to_string(scalars) + "\n";
    for (const Export& e : ex) {
      static const char* type[] = {"float", "double", "int", "unsigned_char"};
      if (e.kind == PropKind::Normal) continue;
      out += vtk_encode_name(e.name.substr(2)) + " 1 " + std::to_string(ix.vertices.size()) + " " +
             type[int(e.kind)] + "\n";
      put_properties(out, mesh, ix, e, true);
      out += "\n";
    }
    for (const Export& e : ex) {
      if (e.kind != PropKind::Normal) continue;
      out += "NORMALS normals float\n";
      put_properties(out, mesh, ix, e, true);
      out += "\n";
    }
  }
  return out;
}

std::string cgal_text(const std::string& path, const Mesh& mesh, bool off) {
  std::ostringstream os;
  if (!off) os << "# osteomap mesh, coordinates in world mm, SPACE=RAS\n";
  const bool ok = off ? CGAL::IO::write_OFF(os, mesh, CGAL::parameters::stream_precision(17))
                      : CGAL::IO::write_OBJ(os, mesh, CGAL::parameters::stream_precision(17));
  if (!ok) throw IoError(path + ": cannot format the mesh");
  std::string text = os.str();
  if (off) {  // the comment goes after the OFF keyword line, which must come first
    const std::size_t eol = text.find('\n');
    if (eol != std::string::npos)
      text.insert(eol + 1, "# osteomap mesh, coordinates in world mm, SPACE=RAS\n");
  }
  return text;
}

[[noreturn]] void unknown_extension(const std::string& path, const std::string& ext, bool writing) {
  throw IoError(path + ": unknown mesh file extension '" + ext + "' (expected " +
                (writing ? ".ply, .vtk, .off or .obj" : ".ply, .vtk, .off, .obj or .stl") + ")");
}

}  // namespace

void read_mesh(const std::string& path, Mesh& mesh) {
  read_mesh(path, mesh, MeshReadOptions{}, nullptr);
}

void read_mesh(const std::string& path, Mesh& mesh, const MeshReadOptions& options, MeshReadReport* report) {
  const std::string ext = lower_extension(path);
  if (ext != ".ply" && ext != ".vtk" && ext != ".off" && ext != ".obj" && ext != ".stl")
    unknown_extension(path, ext, false);
  read_mesh_bytes(load_file(path), path, mesh, options, report);
}

void read_mesh_bytes(const std::string& data, const std::string& path, Mesh& mesh,
                     const MeshReadOptions& options, MeshReadReport* report) {
  const std::string ext = lower_extension(path);
  if (ext != ".ply" && ext != ".vtk" && ext != ".off" && ext != ".obj" && ext != ".stl")
    unknown_extension(path, ext, false);
  if (trim(data).empty()) throw IoError(path + ": empty file");
  MeshReadReport rep;
  RawMesh m;
  if (ext == ".ply") {
    m = PlyReader(path, data).read();
  } else if (ext == ".vtk") {
    m = VtkReader(path, data).read();
  } else if (ext == ".obj") {
    m = read_obj(path, data);
    m.header_text = hash_comments(data);
  } else if (ext == ".off") {
    m = read_off(path, data);
    m.header_text = hash_comments(data);
  } else {
    m = read_stl(path, data);
    m.header_text = stl_header(data);
  }
  apply_space(m, options, rep);
  if (options.rename_reserved_properties) rename_reserved(m, rep);
  Mesh result;
  try {
    if (ext == ".stl")
      result = build_mesh_from_stl(path, m, options, rep);
    else if (options.topology == MeshReadOptions::Topology::Repair)
      result = build_mesh_repaired(path, m, options, rep);
    else
      result = build_mesh(path, m, options, rep);
  } catch (const std::bad_alloc&) {
    throw IoError(path + ": out of memory building the mesh (" + std::to_string(m.points.size()) +
                  " vertices, " + std::to_string(m.polygons.size()) + " faces)");
  }
  if (rep.polygons_triangulated > 0)
    rep.notes.push_back(std::to_string(rep.polygons_triangulated) +
                        " polygons of more than 3 vertices triangulated");
  mesh = std::move(result);
  if (report) *report = std::move(rep);
}

MirrorCheck check_lps_mirror(const Mesh& mesh, const Grid& grid) {
  MirrorCheck c;
  std::int64_t n = 0, in = 0, in_mirror = 0;
  auto inside = [&](const Vec3& p) {
    const Vec3 u = grid.to_index(p);
    for (int d = 0; d < 3; ++d)
      if (!(u[d] >= -0.5 && u[d] <= double(grid.dims()[std::size_t(d)]) - 0.5)) return false;
    return true;
  };
  for (const VertexIndex v : mesh.vertices()) {
    const Point3& p = mesh.point(v);
    ++n;
    in += inside(Vec3(p.x(), p.y(), p.z()));
    in_mirror += inside(Vec3(-p.x(), -p.y(), p.z()));
  }
  if (n > 0) {
    c.inside_fraction = double(in) / double(n);
    c.mirrored_inside_fraction = double(in_mirror) / double(n);
  }
  return c;
}

void write_mesh(const std::string& path, const Mesh& mesh) {
  const std::string bytes = mesh_bytes(path, mesh);
  write_file_atomically(path,
                        [&](std::ostream& os) { os.write(bytes.data(), std::streamsize(bytes.size())); });
}

void write_meshes(const std::vector<MeshFile>& files) {
  std::vector<std::exception_ptr> failed(files.size());
  tbb::parallel_for(std::size_t(0), files.size(), [&](std::size_t i) {
    try {
      write_mesh(files[i].path, *files[i].mesh);
    } catch (...) {
      failed[i] = std::current_exception();
    }
  });
  for (const auto& e : failed)
    if (e) std::rethrow_exception(e);
}

std::string mesh_bytes(const std::string& path, const Mesh& mesh) {
  const std::string ext = lower_extension(path);
  std::string bytes;
  if (ext == ".ply")
    bytes = ply_bytes(path, mesh);
  else if (ext == ".vtk")
    bytes = vtk_bytes(path, mesh);
  else if (ext == ".off" || ext == ".obj")
    bytes = cgal_text(path, mesh, ext == ".off");
  else if (ext == ".stl")
    throw IoError(path +
                  ": writing .stl is not supported (it cannot hold vertex properties); use .ply or .vtk");
  else
    unknown_extension(path, ext, true);
  return bytes;
}

std::vector<std::string> exported_vertex_properties(const Mesh& mesh) {
  // (collect_exports throws IoError on two properties of one name, as write_mesh would)
  std::vector<std::string> names;
  for (const Export& e : collect_exports(mesh)) names.push_back(e.name);
  return names;
}

}  // namespace osteomap::io
