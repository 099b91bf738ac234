#pragma once
// The "provenance" block of summary.json (provenance.h), and the one place that writes it.
#include <nlohmann/json.hpp>

#include "osteomap/io/provenance.h"

namespace osteomap::io::internal {

//! {"osteomap": {version, project_version, git_describe, compiler, build_type}, "host_os", "start_utc",
//!  "command", "argv", "options": {"--flag": "value", …}, "job": {field: value, …}, "threads",
//!  "threads_option", "inputs": [{role, path, size_bytes, sha256[, files: [{path, size_bytes, sha256}]]}],
//!  "stages_ms": {stage: ms, …}, "wall_ms"}.
nlohmann::ordered_json provenance_json(const Provenance& p);

}  // namespace osteomap::io::internal
