#pragma once
//! \file errors.h
//! \brief Typed exceptions of osteomap, thrown in every build type (never `assert` on user input).
//!
//! Every error carries a one-line message and, separately, the *input* it is about: a file path, a label
//! ("label 22"), an option name ("search_radius_mm"), or a role that the throwing function documents
//! ("baseline_labels"). what() is "<input>: <message>" (or the message alone), so a caller that knows more —
//! the file behind a role, the command-line flag behind an option — re-raises the same type with a better
//! input (`reraise_as`, `reraise_within`) instead of parsing the text.
//!
//! The command line maps InvalidInput (and InvalidOption), IoError and TopologyError to exit code 2 ("bad
//! input"), NotConverged to exit code 4 ("the method did not converge on these data"), and every other
//! exception to exit code 1 ("internal error": a bug of osteomap).
#include <stdexcept>
#include <string>

namespace osteomap {

//! Base class of every osteomap error.
class Error : public std::runtime_error {
 public:
  //! \param message  one line, without the input (e.g. "mesh not closed, 14 boundary edges")
  //! \param input    what it is about (a path, "label 22", an option or a documented role); may be empty
  explicit Error(const std::string& message, const std::string& input = {})
      : std::runtime_error(input.empty() ? message : input + ": " + message),
        message_(message),
        input_(input) {}
  ~Error() override = default;

  const std::string& message() const noexcept { return message_; }  //!< the message without the input
  const std::string& input() const noexcept { return input_; }      //!< the input it is about ("" = unsaid)

  //! Throws a copy of the same dynamic type whose input is `input` (replacing the current one).
  [[noreturn]] void reraise_as(const std::string& input) const {
    raise(message_, input);
    throw Error(message_, input);  // not reached: raise always throws
  }
  //! Throws a copy of the same dynamic type within an outer input: "outer: <input>: <message>".
  [[noreturn]] void reraise_within(const std::string& outer) const {
    reraise_as(input_.empty() ? outer : outer + ": " + input_);
  }

 protected:
  [[noreturn]] virtual void raise(const std::string& message, const std::string& input) const {
    throw Error(message, input);
  }

 private:
  std::string message_, input_;
};

#define OSTEOMAP_DEFINE_ERROR(Name, Base)                                                          \
  class Name : public Base {                                                                       \
   public:                                                                                         \
    using Base::Base;                                                                              \
                                                                                                   \
   protected:                                                                                      \
    [[noreturn]] void raise(const std::string& message, const std::string& input) const override { \
      throw Name(message, input);                                                                  \
    }                                                                                              \
  };

//! The caller's data violate a documented precondition (mismatched grids, NaN spacing, empty label...).
OSTEOMAP_DEFINE_ERROR(InvalidInput, Error)

//! An option is out of its documented range or inconsistent with another; input() names the option field
//! (e.g. "search_radius_mm"), which a command line maps to its flag.
OSTEOMAP_DEFINE_ERROR(InvalidOption, InvalidInput)

//! A file cannot be read or written, or its content is corrupt or truncated.
OSTEOMAP_DEFINE_ERROR(IoError, Error)

//! A mesh does not have the topology an algorithm needs (open, non-manifold, self-intersecting).
OSTEOMAP_DEFINE_ERROR(TopologyError, Error)

//! An iterative method did not reach its tolerance, or a fit failed its checks, where the function
//! documents that this is an error rather than a reported outcome.
OSTEOMAP_DEFINE_ERROR(NotConverged, Error)

#undef OSTEOMAP_DEFINE_ERROR

}  // namespace osteomap
