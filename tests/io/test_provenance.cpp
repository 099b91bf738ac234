// The provenance record of summary.json (io/provenance.h): SHA-256 against the FIPS 180-4 vectors and
// against sha256sum, directory inputs, the stage timer, the UTC time format, the build record.
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>
#include <thread>

#include "osteomap/core/errors.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/provenance.h"
#include "support.h"

using namespace osteomap;
using namespace osteomap::io;
using osteomap::test::TempDir;
namespace fs = std::filesystem;

namespace {

void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary);
  f << bytes;
  REQUIRE(f.good());
}

//! The digest `sha256sum` prints for a file (the oracle that does not share our code).
std::string sha256sum_of(const fs::path& p) {
  const fs::path out = p.string() + ".sum";
  const std::string cmd = "sha256sum \"" + p.string() + "\" > \"" + out.string() + "\"";
  REQUIRE(std::system(cmd.c_str()) == 0);
  std::ifstream f(out);
  std::string digest;
  f >> digest;
  fs::remove(out);
  REQUIRE(digest.size() == 64);
  return digest;
}

}  // namespace

TEST_CASE("sha256 of the FIPS 180-4 test vectors", "[io][provenance]") {
  CHECK(sha256_hex("", 0) == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  CHECK(sha256_hex("abc", 3) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string two_blocks = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
  CHECK(sha256_hex(two_blocks.data(), two_blocks.size()) ==
        "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST_CASE("sha256_file agrees with the known digest and with sha256sum across read blocks",
          "[io][provenance]") {
  TempDir d("provenance_sha");
  // One million 'a': the FIPS 180-4 long-message vector.
  const fs::path million = d.path() / "a_million";
  write_bytes(million, std::string(1000000, 'a'));
  std::uintmax_t size = 0;
  const std::string h = sha256_file(million.string(), &size);
  CHECK(h == "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  CHECK(size == 1000000);
  CHECK(h == sha256sum_of(million));

  // Sizes around the 1 MiB read block (the last read short, empty, or exactly one block).
  for (std::size_t n :
       {std::size_t(0), std::size_t(1) << 20, (std::size_t(1) << 20) + 1, 3 * (std::size_t(1) << 20) + 17}) {
    INFO(n);
    std::string bytes(n, '\0');
    for (std::size_t i = 0; i < n; ++i) bytes[i] = char((i * 2654435761u) >> 13);
    const fs::path p = d.path() / ("f" + std::to_string(n));
    write_bytes(p, bytes);
    CHECK(sha256_file(p.string(), &size) == sha256sum_of(p));
    CHECK(size == n);
  }
  CHECK_THROWS_AS(sha256_file((d.path() / "missing").string()), IoError);
}

TEST_CASE("describe_inputs: files, a folder hashed file by file in sorted order, missing inputs flagged",
          "[io][provenance]") {
  TempDir d("provenance_inputs");
  const fs::path dir = d.path() / "series";
  fs::create_directories(dir / "sub");
  write_bytes(dir / "b.dcm", "second");
  write_bytes(dir / "a.dcm", "first");
  write_bytes(dir / "sub" / "c.dcm", "third, deeper");
  write_bytes(d.path() / "one.nii", "image bytes");

  for (int threads : {1, 2}) {
    ThreadLimit limit(threads);
    const auto in = describe_inputs({{"image", (d.path() / "one.nii").string()},
                                     {"unused", ""},
                                     {"series", dir.string()},
                                     {"labels", (d.path() / "missing.nii").string()}});
    REQUIRE(in.size() == 3);  // the empty path is skipped
    CHECK(in[0].role == "image");
    CHECK_FALSE(in[0].directory);
    CHECK(in[0].size_bytes == 11);
    CHECK(in[0].sha256 == sha256sum_of(d.path() / "one.nii"));
    CHECK(in[0].error.empty());

    const InputFile& s = in[1];
    CHECK(s.directory);
    REQUIRE(s.files.size() == 3);
    CHECK(s.files[0].path == "a.dcm");
    CHECK(s.files[1].path == "b.dcm");
    CHECK(s.files[2].path == "sub/c.dcm");
    CHECK(s.size_bytes == 5 + 6 + 13);
    std::string listing;
    for (const auto& f : s.files) {
      CHECK(f.sha256 == sha256sum_of(dir / f.path));
      listing += sha256sum_of(dir / f.path) + "  " + f.path + "\n";
    }
    // The folder's digest is that of its sha256sum-style listing.
    write_bytes(d.path() / "listing.txt", listing);
    CHECK(s.sha256 == sha256sum_of(d.path() / "listing.txt"));

    CHECK(in[2].role == "labels");
    CHECK(in[2].sha256.empty());
    CHECK(in[2].error == "not found");
  }
}

TEST_CASE("RunRecorder: disjoint stages in order, their sum within the wall time, threads as limited",
          "[io][provenance]") {
  ThreadLimit limit(1);
  Invocation inv;
  inv.argv = {"osteomap", "mesh"};
  inv.threads_option = 1;
  RunRecorder rec("mesh", inv);
  rec.job_field("out_dir", "x");
  rec.stage("read");
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  rec.stage("surfaces");
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  rec.stage("read");  // a name seen before adds up
  std::this_thread::sleep_for(std::chrono::milliseconds(10));
  rec.end_stage();
  std::this_thread::sleep_for(std::chrono::milliseconds(10));  // outside every stage
  rec.stage("write");
  const Provenance p = rec.snapshot();
  CHECK(p.command == "mesh");
  CHECK(p.invocation.argv == inv.argv);
  CHECK(p.threads == 1);
  REQUIRE(p.job.size() == 1);
  CHECK(p.job[0] == std::pair<std::string, std::string>("out_dir", "x"));
  REQUIRE(p.stages.size() == 3);
  CHECK(p.stages[0].stage == "read");
  CHECK(p.stages[1].stage == "surfaces");
  CHECK(p.stages[2].stage == "write");
  CHECK(p.stages[0].ms >= 40.0);
  CHECK(p.stages[1].ms >= 20.0);
  CHECK(p.stages[2].ms >= 0.0);
  double sum = 0;
  for (const auto& s : p.stages) sum += s.ms;
  CHECK(sum <= p.wall_ms);
  CHECK(p.wall_ms >=
        sum + 10.0 - 1e-9);  // the gap between end_stage and "write" counts in the wall time only
  CHECK(std::regex_match(p.start_utc, std::regex(R"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z)")));
  CHECK_FALSE(p.host_os.empty());
}

TEST_CASE("iso8601_utc and the build record", "[io][provenance]") {
  using namespace std::chrono;
  CHECK(iso8601_utc(system_clock::time_point{}) == "1970-01-01T00:00:00.000Z");
  CHECK(iso8601_utc(system_clock::time_point{milliseconds(1234567890123)}) == "2009-02-13T23:31:30.123Z");
  const BuildInfo& b = build_info();
  CHECK(b.project_version == OSTEOMAP_VERSION);
  CHECK_FALSE(b.version.empty());
  CHECK(b.version == (b.git_describe.empty() ? b.project_version : b.git_describe));
  CHECK_FALSE(b.compiler.empty());
}
