#pragma once
// Conversions between numpy arrays and osteomap's volumes and meshes, shared by the binding sources.
//
// Volumes: a 3-D array indexed [i, j, k] (shape (nx, ny, nz), as nibabel's get_fdata()), any memory order
// (copied into osteomap's x-fastest layout, which is numpy's Fortran order), with a 4×4 index→world affine
// in world mm. Meshes: vertices (n, 3) real, faces (m, 3) integer (0-based), copied. Every refusal is an
// osteomap::InvalidInput whose input() names the argument ("vertices", "image", …).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/parallel.h"
#include "osteomap/core/volume.h"

namespace osteomap::python {
namespace py = pybind11;

//! A 4×4 finite affine whose last row is (0, 0, 0, 1). \throw InvalidInput naming `what`.
Mat4 affine_from(const py::handle& a, const char* what = "affine");
py::array_t<double> affine_to_numpy(const Mat4& a);
//! A real 3-D array → float32 voxels (a finite value beyond float32 is refused, NaN kept).
ImageVolume image_from(const py::handle& array, const Mat4& affine, const char* what = "image");
//! An integer (or bool, or integer-valued float) 3-D array → int32 labels.
LabelVolume labels_from(const py::handle& array, const Mat4& affine, const char* what = "labels");
//! Voxels as an array of shape (nx, ny, nz) in Fortran order, owning the moved data.
py::array image_to_numpy(ImageVolume&& v);
py::array labels_to_numpy(LabelVolume&& v);
py::array bytes_to_numpy(Volume<std::uint8_t>&& v);

//! require_label_map (label_checks.h), its error re-raised about `role` ("labels", "baseline_labels").
void require_mask(const LabelVolume& labels, const char* role);

//! A triangle mesh from vertices (n, 3) and faces (m, 3). \throw InvalidInput naming the argument (shape,
//! dtype, NaN, an index out of range, a face that Surface_mesh cannot add: non-manifold or misoriented).
std::shared_ptr<Mesh> mesh_from(const py::handle& vertices, const py::handle& faces);
//! (V, F): float64 (n, 3), int64 (m, 3), vertices in index order (removed elements skipped).
py::tuple mesh_to_numpy(const Mesh& mesh);
//! Every per-vertex property of the mesh ("v:hu_external" → key "hu_external") as an array: float32,
//! float64, int32, uint8, or (n, 3) float64 for vectors.
py::dict vertex_properties(const Mesh& mesh);
//! {"vertices": V, "faces": F, <the vertex properties>}.
py::dict mesh_dict(const Mesh& mesh);

//! Points (n, 3) real, finite.
std::vector<Vec3> points_from(const py::handle& points, const char* what);
//! A 1-D real array (NaN allowed unless finite).
std::vector<double> values_from(const py::handle& values, const char* what, bool finite);
py::array_t<double> to_numpy(const std::vector<double>& v);
py::array_t<double> vec3_to_numpy(const Vec3& v);
Vec3 vec3_from(const py::handle& v, const char* what);

//! A labels=/only= argument: None, an int or a sequence of ints.
std::vector<int> label_list(const py::handle& v, const char* what);

//! threads= (None: every hardware thread; else ≥ 1) for the duration of a call, with the GIL released.
class Work {
 public:
  explicit Work(const std::optional<int>& threads);
  ~Work();

 private:
  std::optional<ThreadLimit> limit_;
  std::optional<py::gil_scoped_release> release_;
};

py::list strings(const std::vector<std::string>& v);

}  // namespace osteomap::python
