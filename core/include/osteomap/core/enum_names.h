#pragma once
//! \file enum_names.h
//! \brief One name table per enum: to_string, parsing, the command line's choices and the JSON reports all
//! read the same table, so an option and its report can never use two vocabularies.
//!
//! Declare the table next to the enum:
//!
//!     enum class InsideMethod { Auto, Exact, Winding, None };
//!     template <> struct EnumNames<InsideMethod> {
//!       static constexpr const char* what = "inside test";            // used in messages
//!       static constexpr std::array<EnumName<InsideMethod>, 4> names{{
//!           {InsideMethod::Auto, "auto"}, {InsideMethod::Exact, "exact"},
//!           {InsideMethod::Winding, "winding"}, {InsideMethod::None, "none"}}};
//!     };
//!
//! then `to_string(InsideMethod::Exact)` is "exact", `parse_enum<InsideMethod>("winding")` is Winding, and
//! `enum_choices<InsideMethod>()` is {"auto", "exact", "winding", "none"}.
//!
//! Outcomes. A result that can end in several ways carries `Status status` (an enum with a table whose first
//! entry is the success, conventionally `Ok` / "ok") and `std::string reason` (why, empty on success);
//! `describe_outcome(status, reason)` is the text reports print: "ok", "failed: no inside voxel".
#include <array>
#include <ostream>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "osteomap/core/errors.h"

namespace osteomap {

template <class E>
struct EnumName {
  E value;
  const char* name;
  const char* reason = nullptr;  //!< optional one-line description (outcome tables: what happened)
};

//! Specialised for every enum that has names (see the file comment).
template <class E>
struct EnumNames;

template <class E, class = void>
struct has_enum_names : std::false_type {};
template <class E>
struct has_enum_names<E, std::void_t<decltype(EnumNames<E>::names)>> : std::true_type {};

//! The name of an enum value ("?" for a value outside the table, which is a bug).
template <class E, std::enable_if_t<has_enum_names<E>::value, int> = 0>
const char* to_string(E value) {
  for (const auto& n : EnumNames<E>::names)
    if (n.value == value) return n.name;
  return "?";
}

//! Streams the name (for messages and test output).
template <class E, std::enable_if_t<has_enum_names<E>::value, int> = 0>
std::ostream& operator<<(std::ostream& os, E value) {
  return os << to_string(value);
}

//! The table's one-line reason of an enum value ("" when the table has none for it).
template <class E, std::enable_if_t<has_enum_names<E>::value, int> = 0>
const char* enum_reason(E value) {
  for (const auto& n : EnumNames<E>::names)
    if (n.value == value) return n.reason ? n.reason : "";
  return "";
}

//! Every value of the enum, in table order.
template <class E>
std::vector<E> enum_values() {
  std::vector<E> out;
  for (const auto& n : EnumNames<E>::names) out.push_back(n.value);
  return out;
}

//! Every name of the enum, in table order.
template <class E>
std::vector<std::string> enum_choices() {
  std::vector<std::string> out;
  for (const auto& n : EnumNames<E>::names) out.emplace_back(n.name);
  return out;
}

//! "a, b or c" of the enum's names (for messages).
template <class E>
std::string enum_choices_text() {
  std::string s;
  const auto& names = EnumNames<E>::names;
  for (std::size_t i = 0; i < names.size(); ++i)
    s += std::string(i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + names[i].name;
  return s;
}

//! The value named `text` (exact match).
//! \throw InvalidOption "unknown <what> 'x' (one of a, b or c)", input = `option` when given.
template <class E>
E parse_enum(std::string_view text, const std::string& option = {}) {
  for (const auto& n : EnumNames<E>::names)
    if (text == n.name) return n.value;
  throw InvalidOption("unknown " + std::string(EnumNames<E>::what) + " '" + std::string(text) + "' (one of " +
                          enum_choices_text<E>() + ")",
                      option);
}

//! "name" on success (an empty reason), else "name: reason".
template <class E>
std::string describe_outcome(E status, const std::string& reason) {
  return reason.empty() ? std::string(to_string(status)) : std::string(to_string(status)) + ": " + reason;
}

}  // namespace osteomap
