#pragma once
// Shared helpers of the test suite: temporary folders, the real-data folder, running the osteomap program.
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace osteomap::test {

namespace fs = std::filesystem;

//! A fresh empty folder under the system temp dir, removed at the end of the scope.
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "t") {
    static int counter = 0;
    path_ = fs::temp_directory_path() /
            ("osteomap_test_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }
  std::string str(const std::string& name = "") const {
    return name.empty() ? path_.string() : (path_ / name).string();
  }

 private:
  fs::path path_;
};

//! ../shared/data beside the checkout, or $OSTEOMAP_SHARED_DATA; empty when absent.
inline std::string shared_data_dir() {
  if (const char* env = std::getenv("OSTEOMAP_SHARED_DATA")) return env;
  const std::string d = OSTEOMAP_SHARED_DATA;
  return fs::is_directory(d) ? d : std::string();
}

//! Path of a file under shared/data, or "" (and a WARN saying the test is skipped) when absent.
inline std::string shared_file(const std::string& rel) {
  const std::string d = shared_data_dir();
  const std::string p = d.empty() ? std::string() : d + "/" + rel;
  if (p.empty() || !fs::exists(p)) {
    WARN("skipped: real data " << rel << " not found (../shared/data absent)");
    return {};
  }
  return p;
}

//! True when OSTEOMAP_REALDATA_REPORT is set (and not "0"): real-data tests then print their figures.
inline bool report_enabled() {
  const char* e = std::getenv("OSTEOMAP_REALDATA_REPORT");
  return e && *e && std::string(e) != "0";
}

//! Runs the osteomap program with the given arguments; returns its exit code. stdout+stderr go to `log`.
inline int run_osteomap(const std::string& args, const std::string& log) {
  const std::string cmd = std::string("\"") + OSTEOMAP_EXE + "\" " + args + " >\"" + log + "\" 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

}  // namespace osteomap::test
