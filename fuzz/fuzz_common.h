#pragma once
// Shared by the fuzz targets: the input goes to a per-process temporary file with the extension the reader
// dispatches on (the readers take paths), osteomap's typed errors are the expected outcome, and anything
// else (another exception, a crash, a sanitizer report, a hang, an out-of-memory) is a finding.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>

#include "osteomap/core/errors.h"

namespace osteomap::fuzz {

//! "/tmp/osteomap_fuzz_<pid>_<tag><ext>" (one per process: libFuzzer jobs run in separate processes).
inline std::string temp_path(const std::string& tag, const std::string& ext) {
  const char* dir = std::getenv("TMPDIR");
  return std::string(dir && *dir ? dir : "/tmp") + "/osteomap_fuzz_" + std::to_string(::getpid()) + "_" +
         tag + ext;
}

inline void write_file(const std::string& path, const std::uint8_t* data, std::size_t size) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(data), std::streamsize(size));
  if (!f) std::abort();
}

//! Runs f; osteomap::Error is the documented answer to a bad input, anything else aborts (a finding).
template <class F>
void expect_clean(F&& f) {
  try {
    f();
  } catch (const osteomap::Error&) {
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osteomap fuzz: escaped exception (would be 'internal error'): %s\n", e.what());
    std::abort();
  } catch (...) {
    std::fprintf(stderr, "osteomap fuzz: escaped non-standard exception\n");
    std::abort();
  }
}

//! Keeps every volume the NIfTI reader may allocate within libFuzzer's memory limit: the reader refuses
//! larger ones (its documented memory budget), which is the behaviour under test.
inline void limit_memory(const char* megabytes = "256") {
  ::setenv("OSTEOMAP_MAX_MEMORY_MB", megabytes, 1);
}

}  // namespace osteomap::fuzz
