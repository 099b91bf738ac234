#pragma once
// The binding sources' entry points (module.cpp calls them).
#include <pybind11/pybind11.h>

namespace osteomap::python {
void bind_surfaces(pybind11::module_& m);  // bind_surfaces.cpp
void bind_followup(pybind11::module_& m);  // bind_followup.cpp
}  // namespace osteomap::python
