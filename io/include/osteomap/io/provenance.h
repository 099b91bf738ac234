#pragma once
//! \file provenance.h
//! \brief How a result was made: the record every command writes as the "provenance" block of its
//! summary.json — the osteomap build (version from `git describe --always --dirty` at build time, compiler,
//! build type), the host, the command line as given and every option's resolved value (defaults included), or
//! for a library caller the job's fields, each input's path, size and SHA-256, the thread count, the UTC
//! start time and the wall time per stage.
//!
//! The block is the one part of a summary.json that changes between two runs on the same inputs (times,
//! threads, the command line); everything else in the file is byte-identical for any thread count.
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace osteomap::io {

//! The build of this osteomap (fixed at build time, cmake/osteomapVersion.cmake).
struct BuildInfo {
  std::string version;          //!< git_describe, or project_version when not built from a git checkout
  std::string project_version;  //!< CMake's PROJECT_VERSION ("0.1.0")
  std::string git_describe;  //!< `git describe --always --dirty` of the sources ("" outside a git checkout)
  std::string compiler;      //!< "GNU 12.2.0"
  std::string build_type;    //!< "Release"
};
const BuildInfo& build_info();

//! The host at run time: uname's system, release and machine, and /etc/os-release's PRETTY_NAME when present
//! ("Linux 6.1.0-18-amd64 x86_64 (Debian GNU/Linux 12 (bookworm))").
std::string host_os();

//! SHA-256 (FIPS 180-4) of bytes, as 64 lower-case hex digits (libcrypto's EVP interface).
std::string sha256_hex(const void* data, std::size_t size);

//! SHA-256 of a file's bytes, read in 1 MiB blocks; its size in bytes goes to `size_bytes` when given.
//! \throw IoError naming the file when it cannot be opened or read.
std::string sha256_file(const std::string& path, std::uintmax_t* size_bytes = nullptr);

//! One input of a run.
struct InputFile {
  std::string role;  //!< "image", "labels", "mesh", "baseline_image", "<subject> image", …
  std::string path;  //!< as given
  bool directory = false;
  std::uintmax_t size_bytes = 0;  //!< a directory: the sum over its files
  //! A file: the SHA-256 of its bytes. A directory: the SHA-256 of its `sha256sum`-style listing, one line
  //! "<sha256>  <relative path>\n" per file in `files`' order.
  std::string sha256;
  //! A directory's regular files (recursively, symbolic links followed), sorted by relative path (byte
  //! order, '/'-separated); `path` relative to the directory, `role` empty.
  std::vector<InputFile> files;
  //! Why the file could not be hashed (a data set's case whose files are missing or unreadable; the job
  //! reports that case as failed), "" when hashed.
  std::string error;
};

//! Size and SHA-256 of a file, or of every file of a directory (see InputFile). A path that is missing or
//! cannot be read is not an error here: its `error` says why.
InputFile describe_input(const std::string& role, const std::string& path);

//! describe_input for every (role, path) with a non-empty path, in the given order; files are hashed in
//! parallel (TBB), the result does not depend on the thread count.
std::vector<InputFile> describe_inputs(const std::vector<std::pair<std::string, std::string>>& role_paths);

//! How a run was asked for. The command line fills it; a library caller may leave it empty (its record then
//! names the job's fields only).
struct Invocation {
  std::vector<std::string> argv;  //!< the command line as given, argv[0] first
  //! Every option of the command and the global ones as resolved: the value given, else the default
  //! ("--sigma" → "0.7"); a flag "true" when given, "false" when not; "" for an option without a value.
  std::vector<std::pair<std::string, std::string>> options;
  int threads_option = -1;  //!< --threads as given (0 = all cores), -1 when not given
};

//! Wall time of one stage, ms.
struct StageTime {
  std::string stage;
  double ms = 0.0;
};

//! The finished record: what summary.json's "provenance" holds.
struct Provenance {
  std::string command;  //!< "mesh", "map", "spine", "followup", "robustness"
  BuildInfo build;
  std::string host_os;
  std::string start_utc;  //!< ISO 8601, "2026-12-17T05:00:03.123Z"
  Invocation invocation;
  //! The job's fields (input paths, output folder, formats, …): what a library caller gave.
  std::vector<std::pair<std::string, std::string>> job;
  std::vector<InputFile> inputs;
  int threads = 0;  //!< worker threads the run could use (TBB's max allowed parallelism as in force)
  std::vector<StageTime> stages;  //!< disjoint intervals in the order first begun (a repeated name adds up)
  double wall_ms = 0.0;           //!< from the record's start to the snapshot; ≥ the sum of the stages
};

//! Collects a run's record while it runs: the clock starts on construction, stage() closes the open stage
//! and opens the next. Thread-safe (stage() may be called from worker threads).
class RunRecorder {
 public:
  RunRecorder(std::string command, Invocation invocation);
  ~RunRecorder();
  RunRecorder(const RunRecorder&) = delete;
  RunRecorder& operator=(const RunRecorder&) = delete;

  //! One field of the job (Provenance::job), in call order.
  void job_field(const std::string& name, const std::string& value);
  //! Ends the open stage (if any) and begins `name`.
  void stage(const std::string& name);
  //! Ends the open stage without beginning another.
  void end_stage();
  //! Hashes the inputs (describe_inputs) as the stage "hash_inputs" and keeps them; then reopens the stage
  //! that was open before.
  void hash_inputs(const std::vector<std::pair<std::string, std::string>>& role_paths);
  //! The record now: the open stage counted up to now, wall time up to now.
  Provenance snapshot() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

//! UTC ISO 8601 with milliseconds ("2026-12-17T05:00:03.123Z").
std::string iso8601_utc(std::chrono::system_clock::time_point t);

}  // namespace osteomap::io
