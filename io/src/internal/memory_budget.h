#pragma once
// The memory a volume being read may take, shared by the NIfTI and DICOM readers (io/src/nifti.cpp).
#include <cstdint>

namespace osteomap::io::internal {

//! What a volume may take in memory, bytes: MemAvailable of /proc/meminfo (Linux), else the physical memory;
//! lowered to $OSTEOMAP_MAX_MEMORY_MB when that is set to a positive number. 0 when nothing is known.
std::uint64_t memory_budget_bytes();

}  // namespace osteomap::io::internal
