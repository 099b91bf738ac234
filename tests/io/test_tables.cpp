// Tests of io/tables and io/atomic_file: deterministic CSV text, atomic writes.
#include <sys/resource.h>

#include <cfloat>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>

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

TEST_CASE("tables: numbers of any length are written whole; messages get a short form",
          "[io][tables][regression]") {
  // Regression (issue 17): a 64-byte buffer cut numbers longer than 63 characters (DBL_MAX has 309 digits).
  const std::string big = io::format_number(DBL_MAX, 3);
  CHECK(big.size() == 309 + 4);
  CHECK(std::strtod(big.c_str(), nullptr) == DBL_MAX);
  CHECK(io::format_number(-1e100, 2).size() == 1 + 101 + 3);
  CHECK(io::format_short(DBL_MAX) == "1.79769e+308");
  CHECK(io::format_short(1e-10) == "1e-10");
  CHECK(io::format_short(-24.0) == "-24");
  CHECK(io::format_short(std::nan("")) == "nan");
}

TEST_CASE("atomic_file: write failures carry the system's reason", "[io][tables][regression]") {
  test::TempDir dir("atomic_errno");
  // A folder that does not exist: the temporary file cannot be created.
  try {
    io::write_file_atomically(dir.str("missing/out.csv"), [](std::ostream& o) { o << "x\n"; });
    FAIL("written");
  } catch (const IoError& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains("out.csv: cannot create a file in") &&
                             Catch::Matchers::Contains("No such file or directory"));
  }
  // A write beyond the file size limit (RLIMIT_FSIZE, this process only): "File too large", as a full disk
  // gives "No space left on device"; nothing is left behind.
  struct rlimit old {};
  REQUIRE(::getrlimit(RLIMIT_FSIZE, &old) == 0);
  void (*previous)(int) = std::signal(SIGXFSZ, SIG_IGN);
  struct rlimit small = old;
  small.rlim_cur = 4096;
  REQUIRE(::setrlimit(RLIMIT_FSIZE, &small) == 0);
  std::string message;
  try {
    io::CsvTable t({"v"});
    for (int i = 0; i < 5000; ++i) t.row().add(i);
    t.write(dir.str("big.csv"));
  } catch (const IoError& e) {
    message = e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, previous);
  CHECK_THAT(message, Catch::Matchers::Contains("big.csv: write failed: File too large"));
  CHECK(std::distance(std::filesystem::directory_iterator(dir.path()),
                      std::filesystem::directory_iterator()) == 0);
}
