// Regression (issue 17): inputs found by the fuzz targets in fuzz/, kept here as text so that every build
// replays them. Each must give osteomap's own error (exit 2 in the program), never another exception
// (exit 1, "internal error"), a crash or a sanitizer report.
#include <catch2/catch.hpp>
#include <string>

#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"

using namespace osteomap;
using osteomap::io::read_mesh_bytes;

namespace {

//! The message of the osteomap::Error that reading `bytes` as `path` throws; fails the test on success or
//! on any other exception.
std::string read_error(const std::string& bytes, const std::string& path) {
  Mesh mesh;
  try {
    read_mesh_bytes(bytes, path, mesh);
  } catch (const Error& e) {
    return e.what();
  } catch (const std::exception& e) {
    FAIL("escaped " << typeid(e).name() << ": " << e.what());
  }
  FAIL("the input was accepted");
  return {};
}

}  // namespace

TEST_CASE("regression: fuzz_off's face of 2^64 - 1 vertices is refused, not a length_error",
          "[regression][mesh_io]") {
  // The finding as libFuzzer wrote it (fuzz/README.md, base64 there): the count, with leading zeros, wrapped
  // the check `k + 1 > tokens`, and `Polygon poly(k)` threw std::length_error.
  const std::string finding = "COFF\n# comment SP)CE=RAS\n00000 4\n" + std::string(59, '0') +
                              "18446744073709551615 4\n3 2 3 4\n3\n0v1 0 9 ";
  const std::string msg = read_error(finding, "finding.off");
  CHECK(msg.find("finding.off") != std::string::npos);
  CHECK(msg.find("fewer than 18446744073709551615 vertices") != std::string::npos);

  // The same count in a well-formed file, and the largest count one below it.
  const std::string head = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n";
  CHECK(read_error(head + "18446744073709551615 0 1 2\n", "a.off").find("fewer than") != std::string::npos);
  CHECK(read_error(head + "18446744073709551614 0 1 2\n", "a.off").find("fewer than") != std::string::npos);
  // A count that equals the tokens present still reads (the boundary of the check).
  Mesh ok;
  REQUIRE_NOTHROW(read_mesh_bytes(head + "3 0 1 2\n", "ok.off", ok));
  CHECK(ok.number_of_faces() == 1);
}
