// Output folders written as a whole (io/output_folder.h): all files or none, never over an input.
#include <unistd.h>

#include <fstream>

#include "osteomap/core/errors.h"
#include "osteomap/io/output_folder.h"
#include "support.h"

using osteomap::IoError;
using osteomap::io::OutputFolder;
using osteomap::test::TempDir;
namespace fs = std::filesystem;

namespace {
void write(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}
std::string read(const fs::path& p) {
  std::ifstream f(p);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
std::size_t entries(const fs::path& dir) {
  std::size_t n = 0;
  for (auto it = fs::directory_iterator(dir); it != fs::directory_iterator(); ++it) ++n;
  return n;
}
}  // namespace

TEST_CASE("output folder: nothing appears until commit, then every file at once", "[io][output]") {
  TempDir d("outfolder");
  const fs::path out = d.path() / "out";
  {
    OutputFolder f(out.string());
    write(fs::path(f.path()) / "a.csv", "a");
    write(fs::path(f.path()) / "meshes" / "b.ply", "b");
    CHECK_FALSE(fs::exists(out));
    f.commit();
  }
  CHECK(read(out / "a.csv") == "a");
  CHECK(read(out / "meshes" / "b.ply") == "b");
  CHECK(entries(d.path()) == 1);  // no temporary folder left beside it
}

TEST_CASE("output folder: an error before commit leaves the folder as it was", "[io][output]") {
  TempDir d("outfolder_fail");
  const fs::path out = d.path() / "out";
  write(out / "old.csv", "old");
  try {
    OutputFolder f(out.string());
    write(fs::path(f.path()) / "old.csv", "new");
    throw std::runtime_error("failure while writing");
  } catch (const std::runtime_error&) {
  }
  CHECK(read(out / "old.csv") == "old");
  CHECK(entries(d.path()) == 1);
  CHECK(entries(out) == 1);
}

TEST_CASE("output folder: committing into an existing folder replaces files of the same name only",
          "[io][output]") {
  TempDir d("outfolder_merge");
  const fs::path out = d.path() / "out";
  write(out / "keep.txt", "keep");
  write(out / "a.csv", "old");
  OutputFolder f(out.string());
  write(fs::path(f.path()) / "a.csv", "new");
  f.commit();
  CHECK(read(out / "a.csv") == "new");
  CHECK(read(out / "keep.txt") == "keep");
}

TEST_CASE("output folder: an output never replaces an input (regression, issue 17)", "[io][output]") {
  TempDir d("outfolder_input");
  const fs::path dir = d.path() / "D";
  write(dir / "bone.ply", "input");
  OutputFolder f(dir.string(), {(dir / "bone.ply").string()});
  write(fs::path(f.path()) / "bone.ply", "output");
  write(fs::path(f.path()) / "texture.csv", "t");
  CHECK_THROWS_AS(f.commit(), IoError);
  CHECK(read(dir / "bone.ply") == "input");
  CHECK_FALSE(fs::exists(dir / "texture.csv"));  // nothing moved
}

TEST_CASE("output folder: a killed process's temporary folder is removed by the next one", "[io][output]") {
  TempDir d("outfolder_stale");
  // A pid that is not running: fork a child that exits at once and wait for it.
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  REQUIRE(child > 0);
  int st = 0;
  ::waitpid(child, &st, 0);
  const fs::path stale = d.path() / (".out.osteomap-tmp-" + std::to_string(child) + "-0");
  write(stale / "half.nii.gz", "x");
  const fs::path mine = d.path() / (".out.osteomap-tmp-" + std::to_string(::getpid()) + "-999");
  write(mine / "alive.txt", "x");  // this process is alive: kept
  {
    OutputFolder f((d.path() / "out").string());
    f.commit();
  }
  CHECK_FALSE(fs::exists(stale));
  CHECK(fs::exists(mine));
}
