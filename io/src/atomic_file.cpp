#include "osteomap/io/atomic_file.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "osteomap/core/errors.h"

namespace osteomap::io {

namespace fs = std::filesystem;

std::string lower_extension(const std::string& path) {
  std::string name = fs::path(path).filename().string();
  std::transform(name.begin(), name.end(), name.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  for (const char* two : {".nii.gz", ".vtk.gz"}) {
    const std::string t(two);
    if (name.size() > t.size() && name.compare(name.size() - t.size(), t.size(), t) == 0) return t;
  }
  const auto dot = name.rfind('.');
  return dot == std::string::npos || dot == 0 ? std::string() : name.substr(dot);
}

AtomicPath::AtomicPath(std::string destination) : destination_(std::move(destination)) {
  static std::atomic<unsigned> counter{0};
  const fs::path dst(destination_);
  const std::string ext = lower_extension(destination_);
  std::string stem = dst.filename().string();
  stem = stem.substr(0, stem.size() - ext.size());
  const std::string tmp_name =
      "." + stem + ".tmp" + std::to_string(::getpid()) + "_" + std::to_string(counter++) + ext;
  temp_ = (dst.parent_path() / tmp_name).string();
}

AtomicPath::~AtomicPath() {
  if (!committed_) {
    std::error_code ec;
    fs::remove(temp_, ec);
  }
}

void AtomicPath::commit() {
  std::error_code ec;
  fs::rename(temp_, destination_, ec);
  if (ec) throw IoError(destination_ + ": cannot move the finished file into place: " + ec.message());
  committed_ = true;
}

namespace {
//! The system's reason for the last failure ("No space left on device"), or a fallback.
std::string reason(int err) {
  return err != 0 ? std::string(std::strerror(err)) : std::string("unknown error");
}
}  // namespace

void write_file_atomically(const std::string& path, const std::function<void(std::ostream&)>& writer) {
  AtomicPath out(path);
  {
    errno = 0;
    std::ofstream f(out.temp(), std::ios::binary | std::ios::trunc);
    if (!f) {
      const int err = errno;
      const std::string dir = fs::path(path).parent_path().string();
      throw IoError(path + ": cannot create a file in " + (dir.empty() ? std::string(".") : dir) + ": " +
                    reason(err));
    }
    errno = 0;
    writer(f);
    if (f) f.flush();
    if (!f) throw IoError(path + ": write failed: " + reason(errno));
    errno = 0;
    f.close();
    if (f.fail()) throw IoError(path + ": write failed when closing the file: " + reason(errno));
  }
  out.commit();
}

void ensure_directory(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) throw IoError(dir + ": cannot create output directory: " + ec.message());
}

}  // namespace osteomap::io
