#pragma once
// Keyword arguments → an options struct, by a table of fields: each field has a name, an accessor of the
// member and a line of documentation; the table sets the fields from **kwargs (an unknown keyword is
// InvalidOption naming it), reports the values used (for a result's provenance) and writes the docstring's
// list of keywords with their defaults, so that the three cannot disagree.
#include <pybind11/pybind11.h>

#include <functional>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/enum_names.h"
#include "osteomap/core/errors.h"

namespace osteomap::python {
namespace py = pybind11;

// --- one value: Python → C++ → Python ---------------------------------------------------------------------
template <class T>
struct Value;

template <>
struct Value<double> {
  static double from(const py::handle& h, const std::string& name) {
    if (!py::isinstance<py::float_>(h) && !py::isinstance<py::int_>(h))
      throw InvalidOption("expected a number", name);
    return h.cast<double>();
  }
  static py::object to(double v) { return py::float_(v); }
  static std::string text(double v) {
    std::ostringstream s;
    s << v;
    return s.str();
  }
};
template <>
struct Value<int> {
  static int from(const py::handle& h, const std::string& name) {
    if (py::isinstance<py::bool_>(h) || !py::isinstance<py::int_>(h))
      throw InvalidOption("expected an integer", name);
    try {
      return h.cast<int>();
    } catch (const py::cast_error&) {
      throw InvalidOption("expected an integer within int32", name);
    }
  }
  static py::object to(int v) { return py::int_(v); }
  static std::string text(int v) { return std::to_string(v); }
};
template <>
struct Value<bool> {
  static bool from(const py::handle& h, const std::string& name) {
    if (!py::isinstance<py::bool_>(h)) throw InvalidOption("expected True or False", name);
    return h.cast<bool>();
  }
  static py::object to(bool v) { return py::bool_(v); }
  static std::string text(bool v) { return v ? "True" : "False"; }
};
template <>
struct Value<std::string> {
  static std::string from(const py::handle& h, const std::string& name) {
    if (!py::isinstance<py::str>(h)) throw InvalidOption("expected a string", name);
    return h.cast<std::string>();
  }
  static py::object to(const std::string& v) { return py::str(v); }
  static std::string text(const std::string& v) { return "\"" + v + "\""; }
};
//! Enums with a name table (enum_names.h): their names.
template <class E>
struct EnumValue {
  static E from(const py::handle& h, const std::string& name) {
    return parse_enum<E>(Value<std::string>::from(h, name), name);
  }
  static py::object to(E v) { return py::str(to_string(v)); }
  static std::string text(E v) { return std::string("\"") + to_string(v) + "\""; }
};
//! Enums with a parse function and a to_string of their own.
template <class E, E (*Parse)(const std::string&)>
struct ParsedValue {
  static E from(const py::handle& h, const std::string& name) {
    try {
      return Parse(Value<std::string>::from(h, name));
    } catch (const InvalidOption&) {
      throw;
    } catch (const InvalidInput& e) {
      throw InvalidOption(e.message(), name);
    }
  }
  static py::object to(E v) { return py::str(to_string(v)); }
  static std::string text(E v) { return std::string("\"") + to_string(v) + "\""; }
};
//! Criteria: "euclidean,internal" or ["euclidean", "internal"].
struct CriteriaValue {
  static std::vector<MapCriterion> from(const py::handle& h, const std::string& name) {
    std::string list;
    if (py::isinstance<py::str>(h)) {
      list = h.cast<std::string>();
    } else {
      for (const auto& x : h) list += (list.empty() ? "" : ",") + Value<std::string>::from(x, name);
    }
    try {
      return parse_criteria(list);
    } catch (const InvalidInput& e) {
      throw InvalidOption(e.message(), name);
    }
  }
  static py::object to(const std::vector<MapCriterion>& v) {
    py::list l;
    for (MapCriterion c : v) l.append(to_string(c));
    return std::move(l);
  }
  static std::string text(const std::vector<MapCriterion>& v) {
    std::string s = "(";
    for (std::size_t i = 0; i < v.size(); ++i)
      s += std::string(i ? ", " : "") + "\"" + to_string(v[i]) + "\"";
    return s + ")";
  }
};

template <class T, class = void>
struct ValueOf {
  using type = Value<T>;
};
template <class T>
struct ValueOf<T, std::enable_if_t<has_enum_names<T>::value>> {
  using type = EnumValue<T>;
};

// --- the table --------------------------------------------------------------------------------------------
template <class O>
class OptionTable {
 public:
  //! `get(O&)` returns a reference to the member; its type picks the conversion (ValueOf), or give V.
  template <class V = void, class Get>
  OptionTable& add(const char* name, Get get, const char* doc) {
    using T = std::decay_t<decltype(get(std::declval<O&>()))>;
    using Conv = std::conditional_t<std::is_void_v<V>, typename ValueOf<T>::type, V>;
    Field f;
    f.name = name;
    f.doc = doc;
    f.set = [get, name](O& o, const py::handle& h) { get(o) = Conv::from(h, name); };
    f.get = [get](const O& o) { return Conv::to(get(const_cast<O&>(o))); };
    f.text = [get](const O& o) { return Conv::text(get(const_cast<O&>(o))); };
    fields_.push_back(std::move(f));
    return *this;
  }
  //! Sets the fields named in kwargs. \throw InvalidOption for an unknown keyword or a bad value.
  void apply(O& o, const py::kwargs& kwargs) const {
    for (const auto& item : kwargs) {
      const std::string key = item.first.cast<std::string>();
      const Field* f = find(key);
      if (!f) {
        std::string names;
        for (const Field& g : fields_) names += (names.empty() ? "" : ", ") + std::string(g.name);
        throw InvalidOption("unknown keyword argument (accepted: " + names + ")", key);
      }
      f->set(o, item.second);
    }
  }
  //! Every field's value, for provenance.
  py::dict values(const O& o) const {
    py::dict d;
    for (const Field& f : fields_) d[f.name] = f.get(o);
    return d;
  }
  //! "Keyword options (default):\n  name=default: doc" lines for a docstring.
  std::string doc(const O& defaults = O{}) const {
    std::string s = "\n\nKeyword options (default value):\n";
    for (const Field& f : fields_)
      s += "  " + std::string(f.name) + "=" + f.text(defaults) + ": " + f.doc + "\n";
    return s;
  }

 private:
  struct Field {
    const char* name;
    const char* doc;
    std::function<void(O&, const py::handle&)> set;
    std::function<py::object(const O&)> get;
    std::function<std::string(const O&)> text;
  };
  const Field* find(const std::string& key) const {
    for (const Field& f : fields_)
      if (key == f.name) return &f;
    return nullptr;
  }
  std::vector<Field> fields_;
};

}  // namespace osteomap::python
