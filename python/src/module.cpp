// The Python module `osteomap`: exceptions, NIfTI and mesh files, the phantoms; the methods are bound in
// bind_surfaces.cpp and bind_followup.cpp.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings.h"
#include "convert.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/jobs.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/provenance.h"

namespace osteomap::python {
namespace {

// The Python classes of osteomap's errors (module attributes; kept alive by the module).
struct ErrorClasses {
  PyObject *error, *invalid_input, *invalid_option, *io_error, *topology, *not_converged;
};
ErrorClasses g_errors{};

PyObject* new_error(py::module_& m, const char* name, PyObject* base, const char* doc) {
  const std::string qualified = std::string("osteomap.") + name;
  PyObject* cls = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, base, nullptr);
  if (!cls) throw py::error_already_set();
  m.add_object(name, py::handle(cls));  // steals a reference: the module holds the class
  Py_INCREF(cls);
  return cls;
}

void raise(PyObject* cls, const Error& e) {
  py::object instance = py::reinterpret_borrow<py::object>(cls)(e.what());
  instance.attr("input") = e.input();
  instance.attr("message") = e.message();
  PyErr_SetObject(cls, instance.ptr());
}

void register_errors(py::module_& m) {
  g_errors.error =
      new_error(m, "Error", PyExc_Exception,
                "Base class of osteomap's errors. str(e) is the one-line message the command line "
                "prints; e.input names what it is about (a path, an argument, an option, a "
                "label), e.message is the message without it.");
  py::tuple ii_bases = py::make_tuple(py::handle(g_errors.error), py::handle(PyExc_ValueError));
  g_errors.invalid_input =
      new_error(m, "InvalidInput", ii_bases.ptr(),
                "The data violate a documented precondition (shape, dtype, NaN, mismatched grids, an "
                "absent label, an image given as a mask). Also a ValueError.");
  g_errors.invalid_option = new_error(m, "InvalidOption", g_errors.invalid_input,
                                      "An option out of its range; e.input names the keyword argument.");
  py::tuple io_bases = py::make_tuple(py::handle(g_errors.error), py::handle(PyExc_OSError));
  g_errors.io_error =
      new_error(m, "IoError", io_bases.ptr(),
                "A file cannot be read or written, or is corrupt or truncated. Also an OSError.");
  py::tuple topo_bases = py::make_tuple(py::handle(g_errors.error), py::handle(PyExc_ValueError));
  g_errors.topology = new_error(m, "TopologyError", topo_bases.ptr(),
                                "A mesh without the topology the method needs (open, non-manifold).");
  py::tuple nc_bases = py::make_tuple(py::handle(g_errors.error), py::handle(PyExc_RuntimeError));
  g_errors.not_converged =
      new_error(m, "NotConverged", nc_bases.ptr(), "An iterative method did not converge on these data.");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InvalidOption& e) {
      raise(g_errors.invalid_option, e);
    } catch (const InvalidInput& e) {
      raise(g_errors.invalid_input, e);
    } catch (const IoError& e) {
      raise(g_errors.io_error, e);
    } catch (const TopologyError& e) {
      raise(g_errors.topology, e);
    } catch (const NotConverged& e) {
      raise(g_errors.not_converged, e);
    } catch (const Error& e) {
      raise(g_errors.error, e);
    }
  });
}

io::NiftiDatatype parse_datatype(const std::string& s) {
  static const std::pair<const char*, io::NiftiDatatype> names[] = {
      {"uint8", io::NiftiDatatype::UInt8},     {"int16", io::NiftiDatatype::Int16},
      {"int32", io::NiftiDatatype::Int32},     {"float32", io::NiftiDatatype::Float32},
      {"float64", io::NiftiDatatype::Float64}, {"int8", io::NiftiDatatype::Int8},
      {"uint16", io::NiftiDatatype::UInt16},   {"uint32", io::NiftiDatatype::UInt32},
      {"int64", io::NiftiDatatype::Int64},     {"uint64", io::NiftiDatatype::UInt64}};
  for (const auto& [name, type] : names)
    if (s == name) return type;
  throw InvalidOption(
      "unknown NIfTI datatype '" + s +
          "' (one of uint8, int8, uint16, int16, uint32, int32, uint64, int64, float32, float64)",
      "dtype");
}

py::dict nifti_info_dict(const io::NiftiInfo& info) {
  py::dict d;
  d["version"] = info.version;
  d["datatype"] = info.datatype_name;
  d["affine_source"] = info.affine_source;
  d["spatial_units"] = info.spatial_units;
  d["scl_slope"] = info.scl_slope;
  d["scl_inter"] = info.scl_inter;
  return d;
}

py::object json_loads(const std::string& text) {
  return py::module_::import("json").attr("loads")(text);
}

std::vector<std::string> name_list(const py::handle& h, const char* what) {
  std::vector<std::string> out;
  if (h.is_none()) return out;
  if (py::isinstance<py::str>(h)) return {h.cast<std::string>()};
  for (const auto& x : h) {
    if (!py::isinstance<py::str>(x)) throw InvalidInput("expected vertebra names such as \"L3\"", what);
    out.push_back(x.cast<std::string>());
  }
  return out;
}

void bind_io(py::module_& m) {
  m.def(
      "read_image",
      [](const std::string& path) {
        io::NiftiInfo info;
        ImageVolume v;
        {
          Work w(std::nullopt);
          v = io::read_image(path, &info);
        }
        const Mat4 a = v.grid.index_to_world();
        return py::make_tuple(image_to_numpy(std::move(v)), affine_to_numpy(a), nifti_info_dict(info));
      },
      py::arg("path"),
      R"(Reads a grey-level NIfTI volume (.nii, .nii.gz; CT in HU after scl_slope/scl_inter, or MRI).

Returns (image, affine, info): image float32 of shape (nx, ny, nz) indexed [i, j, k] (Fortran order, as
nibabel's get_fdata()), affine the 4×4 index→world matrix in world mm (RAS+; sform, else qform, else pixdim:
info["affine_source"]), info the header's version, datatype and scaling. The same checks as the command line
(truncated or corrupt files, 4-D series, absurd sizes, bad affines): IoError or InvalidInput naming the file.)");
  m.def(
      "read_labels",
      [](const std::string& path) {
        LabelVolume v;
        std::vector<std::string> warnings;
        {
          Work w(std::nullopt);
          v = io::read_label_mask(path, &warnings);
        }
        const Mat4 a = v.grid.index_to_world();
        return py::make_tuple(labels_to_numpy(std::move(v)), affine_to_numpy(a), strings(warnings));
      },
      py::arg("path"),
      R"(Reads a label mask: a NIfTI file (integer labels, or a float file holding integers) or a
TotalSegmentator folder of per-class masks, as `osteomap --labels` does: an image given as a mask (negative
values, too many distinct values) is refused.

Returns (labels, affine, warnings): labels int32 of shape (nx, ny, nz) indexed [i, j, k], affine 4×4
index→world in world mm, warnings (overlapping masks of a folder).)");
  m.def(
      "write_image",
      [](const std::string& path, const py::object& image, const py::object& affine,
         const std::string& dtype) {
        const ImageVolume v = image_from(image, affine_from(affine));
        const io::NiftiDatatype t = parse_datatype(dtype);
        Work w(std::nullopt);
        io::write_image(path, v, t);
      },
      py::arg("path"), py::arg("image"), py::arg("affine"), py::arg("dtype") = "float32",
      R"(Writes a grey-level volume (shape (nx, ny, nz) indexed [i, j, k], affine 4×4 index→world, world mm)
as .nii or .nii.gz, atomically (a temporary file renamed when complete). dtype: the NIfTI datatype
("float32", "int16", …); integer types round to nearest and are range-checked.)");
  m.def(
      "write_labels",
      [](const std::string& path, const py::object& labels, const py::object& affine,
         const std::string& dtype) {
        const LabelVolume v = labels_from(labels, affine_from(affine));
        const io::NiftiDatatype t = parse_datatype(dtype);
        Work w(std::nullopt);
        io::write_labels(path, v, t);
      },
      py::arg("path"), py::arg("labels"), py::arg("affine"), py::arg("dtype") = "int16",
      "Writes a label mask (integer array of shape (nx, ny, nz), affine 4×4 index→world, world mm) as "
      ".nii or .nii.gz, atomically.");
  m.def(
      "read_mesh",
      [](const std::string& path) {
        Mesh mesh;
        {
          Work w(std::nullopt);
          io::read_mesh(path, mesh);
        }
        return mesh_dict(mesh);
      },
      py::arg("path"),
      R"(Reads a mesh file (.ply, .vtk, .off, .obj, .stl; world mm) with its per-vertex properties.

Returns a dict: "vertices" float64 (n, 3), "faces" int64 (m, 3), and one array per vertex property (the
columns osteomap writes: "hu_external", "map_status", "region", …).)");
  m.def(
      "write_mesh",
      [](const std::string& path, const py::object& vertices, const py::object& faces) {
        const std::shared_ptr<Mesh> mesh = mesh_from(vertices, faces);
        Work w(std::nullopt);
        io::write_mesh(path, *mesh);
      },
      py::arg("path"), py::arg("vertices"), py::arg("faces"),
      "Writes a triangle mesh (vertices (n, 3) in world mm, faces (m, 3)) as .ply, .vtk, .off or .obj by the "
      "file name, atomically.");
  m.def(
      "check_label_map",
      [](const py::object& labels, const py::object& affine) {
        const LabelVolume v = labels_from(labels, affine_from(affine));
        Work w(std::nullopt);
        require_mask(v, "labels");
      },
      py::arg("labels"), py::arg("affine"),
      "Raises InvalidInput when an array is not a label mask (negative values, too many distinct values: an "
      "image given as a mask), as the command line's --labels check.");
}

void bind_phantoms(py::module_& m) {
  m.def(
      "spine_phantom",
      [](std::uint64_t seed, const py::object& spacing, double noise_hu, const py::object& osteoporotic,
         const py::object& fractured, int supersampling, std::optional<int> threads) {
        SpinePhantomOptions o;
        o.seed = seed;
        o.spacing_mm = vec3_from(spacing, "spacing_mm");
        o.noise_hu = noise_hu;
        o.osteoporotic = name_list(osteoporotic, "osteoporotic");
        o.fractured = name_list(fractured, "fractured");
        o.supersampling = supersampling;
        SpinePhantom p;
        std::string truth;
        {
          Work w(threads);
          p = make_spine_phantom(o);
          truth = spine_phantom_truth_json(p);
        }
        const Mat4 a = p.ct.grid.index_to_world();
        py::dict d;
        d["image"] = image_to_numpy(std::move(p.ct));
        d["labels"] = labels_to_numpy(std::move(p.labels));
        d["regions"] = bytes_to_numpy(std::move(p.regions));
        d["affine"] = affine_to_numpy(a);
        d["truth"] = json_loads(truth);
        return d;
      },
      py::arg("seed") = 1, py::arg("spacing_mm") = std::vector<double>{0.5, 0.5, 1.0},
      py::arg("noise_hu") = 20.0, py::arg("osteoporotic") = py::none(), py::arg("fractured") = py::none(),
      py::arg("supersampling") = 3, py::arg("threads") = py::none(),
      R"(The lumbar spine phantom L1–L5 of `osteomap phantom spine`, the same bytes for the same arguments.

Returns a dict: "image" (CT, HU, float32 (nx, ny, nz)), "labels" (VerSe ids 20–24, int32), "regions" (1 body,
2 arch, 3 processes, uint8), "affine" (4×4 index→world, world mm) and "truth" (phantom.json: body centroids in
world mm, design thresholds T1/T2, dimensions). osteoporotic / fractured: vertebra names such as ["L3"].)");
  m.def(
      "wrist_phantom",
      [](std::uint64_t seed, const py::object& spacing, int erosions, bool healing, int oedema,
         double noise_sigma, double max_rotation_deg, double max_translation_mm, int supersampling,
         std::optional<int> threads) {
        WristPhantomOptions o;
        o.seed = seed;
        o.spacing_mm = vec3_from(spacing, "spacing_mm");
        o.erosions = erosions;
        o.healing = healing;
        o.oedema = oedema;
        o.noise_sigma = noise_sigma;
        o.max_rotation_deg = max_rotation_deg;
        o.max_translation_mm = max_translation_mm;
        o.supersampling = supersampling;
        std::optional<WristPhantom> p;
        std::string truth;
        {
          Work w(threads);
          p.emplace(make_wrist_phantom(o));
          truth = wrist_phantom_truth_json(*p);
        }
        const Mat4 a = p->baseline_image.grid.index_to_world();
        py::dict d;
        d["baseline_image"] = image_to_numpy(std::move(p->baseline_image));
        d["baseline_labels"] = labels_to_numpy(std::move(p->baseline_labels));
        d["followup_image"] = image_to_numpy(std::move(p->followup_image));
        d["followup_labels"] = labels_to_numpy(std::move(p->followup_labels));
        d["eroded_truth"] = bytes_to_numpy(std::move(p->eroded_truth));
        d["healed_truth"] = bytes_to_numpy(std::move(p->healed_truth));
        d["affine"] = affine_to_numpy(a);
        d["truth"] = json_loads(truth);
        return d;
      },
      py::arg("seed") = 1, py::arg("spacing_mm") = std::vector<double>{0.4, 0.4, 0.8},
      py::arg("erosions") = 4, py::arg("healing") = true, py::arg("oedema") = 0,
      py::arg("noise_sigma") = 0.02, py::arg("max_rotation_deg") = 3.0, py::arg("max_translation_mm") = 1.5,
      py::arg("supersampling") = 3, py::arg("threads") = py::none(),
      R"(The wrist follow-up phantom of `osteomap phantom wrist` (15 bones, erosions in the follow-up), the same
bytes for the same arguments. Returns a dict: "baseline_image", "followup_image" (intensities in [0, 1],
float32), "baseline_labels", "followup_labels" (int32, bones 1–15), "eroded_truth", "healed_truth" (uint8,
follow-up grid), "affine" (both exams share the grid; world mm) and "truth" (wrist_phantom.json).)");
}

}  // namespace
}  // namespace osteomap::python

PYBIND11_MODULE(osteomap, m) {
  using namespace osteomap::python;
  m.doc() = R"(osteomap: bone surfaces, texture mapping, spine regions and follow-up erosion from CT/MRI.

Every coordinate is world millimetres in the NIfTI RAS+ scanner frame: world = affine @ (i, j, k, 1), with
volumes as arrays of shape (nx, ny, nz) indexed [i, j, k] and voxel centres at integer indices. Meshes are
(vertices (n, 3) float64 mm, faces (m, 3) int64). Long calls release the GIL; threads= limits the worker
threads (None: all), and results do not depend on it. Errors are osteomap.Error subclasses with the command
line's one-line messages.)";
  m.attr("__version__") = osteomap::io::build_info().version;
  register_errors(m);
  bind_io(m);
  bind_phantoms(m);
  bind_surfaces(m);
  bind_followup(m);
}
