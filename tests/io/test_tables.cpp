// Tests of io/tables and io/atomic_file: deterministic CSV text, atomic writes.
#include <filesystem>
#include <fstream>

#include "osteomap/core/errors.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/tables.h"
#include "support.h"

using namespace osteomap;

TEST_CASE("tables: number formatting and CSV quoting", "[io][tables]") {
  CHECK(io::format_number(1.23456, 3) == "1.235");
  CHECK(io::format_number(-0.0001, 3) == "0.000");
  CHECK(io::format_number(std::nan(""), 2) == "nan");
  CHECK(io::format_number(-INFINITY, 2) == "-inf");
  io::CsvTable t({"name", "value"});
  t.row().add("plain").add(2.5, 1);
  t.row().add("with, comma \"q\"").add(7);
  CHECK(t.str() == "name,value\nplain,2.5\n\"with, comma \"\"q\"\"\",7\n");
  io::CsvTable bad({"a", "b"});
  bad.row().add("only one");
  REQUIRE_THROWS(bad.str());
}

TEST_CASE("atomic_file: complete files only, temporary removed on failure", "[io][tables]") {
  test::TempDir dir("atomic");
  const std::string path = dir.str("out.csv");
  io::write_file_atomically(path, [](std::ostream& o) { o << "hello\n"; });
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  CHECK(line == "hello");
  REQUIRE_THROWS(io::write_file_atomically(dir.str("fail.csv"), [](std::ostream& o) {
    o << "partial";
    throw IoError("simulated failure");
  }));
  CHECK_FALSE(std::filesystem::exists(dir.str("fail.csv")));
  std::size_t files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) files += e.is_regular_file();
  CHECK(files == 1);  // only out.csv: no temporary left behind
  CHECK(io::lower_extension("a/B.NII.GZ") == ".nii.gz");
  CHECK(io::lower_extension("mesh.Ply") == ".ply");
  REQUIRE_THROWS_AS(io::write_file_atomically(dir.str("no/such/dir/x.csv"), [](std::ostream&) {}), IoError);
}
