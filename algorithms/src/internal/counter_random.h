#pragma once
// Counter-based random numbers: a value is a pure function of its key (seed, stream, label, index, draw),
// built by chaining splitmix64, so a parallel loop gets the same numbers for any thread count or visiting
// order (no engine state is shared or advanced).
#include <cstdint>

#include "internal/phantom_random.h"

namespace osteomap::internal {

//! 64 random bits keyed by (seed, stream, label, index, draw); every argument changes the output.
inline std::uint64_t counter_bits(std::uint64_t seed, std::uint64_t stream, std::int64_t label,
                                  std::int64_t index, std::uint64_t draw = 0) {
  std::uint64_t h = splitmix64(seed);
  h = splitmix64(h ^ stream);
  h = splitmix64(h ^ std::uint64_t(label));
  h = splitmix64(h ^ std::uint64_t(index));
  return splitmix64(h ^ draw);
}

//! Uniform deviate in (0, 1) from 64 random bits (the top 53 bits, centred in their cell).
inline double bits_to_uniform(std::uint64_t bits) {
  return (double(bits >> 11) + 0.5) * 0x1.0p-53;
}

//! Uniform deviate in (0, 1) keyed as counter_bits.
inline double counter_uniform(std::uint64_t seed, std::uint64_t stream, std::int64_t label,
                              std::int64_t index, std::uint64_t draw = 0) {
  return bits_to_uniform(counter_bits(seed, stream, label, index, draw));
}

}  // namespace osteomap::internal
