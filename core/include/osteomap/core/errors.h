#pragma once
//! \file errors.h
//! \brief Typed exceptions of osteomap, thrown in every build type (never `assert` on user input).
//!
//! The command line maps InvalidInput, IoError and TopologyError to exit code 2 ("bad input") and every
//! other exception to exit code 1 ("internal error"). Messages are one line and name the offending file,
//! label or element, e.g. "mask.nii.gz: label 22: mesh not closed, 14 boundary edges".
#include <stdexcept>
#include <string>

namespace osteomap {

//! Base class of every osteomap error.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

//! The caller's data violate a documented precondition (mismatched grids, NaN spacing, empty label...).
class InvalidInput : public Error {
 public:
  using Error::Error;
};

//! A file cannot be read or written, or its content is corrupt or truncated.
class IoError : public Error {
 public:
  using Error::Error;
};

//! A mesh does not have the topology an algorithm needs (open, non-manifold, self-intersecting).
class TopologyError : public Error {
 public:
  using Error::Error;
};

//! An iterative method did not reach its tolerance.
class NotConverged : public Error {
 public:
  using Error::Error;
};

}  // namespace osteomap
