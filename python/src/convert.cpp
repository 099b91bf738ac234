#include "convert.h"

#include <cmath>
#include <limits>

#include "osteomap/algorithms/label_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"

namespace osteomap::python {
namespace {

std::string shape_text(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d) s += (d ? ", " : "") + std::to_string(a.shape(d));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

std::string dtype_text(const py::array& a) {
  return py::str(a.dtype()).cast<std::string>();
}

py::array as_array(const py::handle& h, const char* what) {
  if (h.is_none()) throw InvalidInput("expected an array, got None", what);
  try {
    return py::array::ensure(h);  // throws on objects numpy cannot read
  } catch (const py::error_already_set&) {
    throw InvalidInput("expected an array", what);
  }
}

// kind: 'f' float, 'i' signed, 'u' unsigned, 'b' bool.
char kind_of(const py::array& a) {
  return a.dtype().kind();
}

bool is_real(char k) {
  return k == 'f' || k == 'i' || k == 'u';
}

Index3 volume_dims(const py::array& a, const char* what) {
  if (a.ndim() != 3)
    throw InvalidInput("expected a 3-D array indexed [i, j, k], got shape " + shape_text(a), what);
  for (int d = 0; d < 3; ++d)
    if (a.shape(d) < 1) throw InvalidInput("empty volume, shape " + shape_text(a), what);
  return {a.shape(0), a.shape(1), a.shape(2)};
}

template <class T>
py::array owned_volume(std::vector<T>&& data, const Index3& dims) {
  auto* held = new std::vector<T>(std::move(data));
  py::capsule owner(held, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  const py::ssize_t s = sizeof(T);
  return py::array_t<T>({py::ssize_t(dims[0]), py::ssize_t(dims[1]), py::ssize_t(dims[2])},
                        {s, s * dims[0], s * dims[0] * dims[1]}, held->data(), owner);
}

// An (n, 3) array of kind `kinds` (e.g. "fiu"), as a C-ordered copy of T.
template <class T>
py::array_t<T, py::array::c_style> rows3(const py::handle& h, const char* what, const char* kinds,
                                         const char* kind_text) {
  const py::array a = as_array(h, what);
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw InvalidInput("expected an array of shape (n, 3), got shape " + shape_text(a), what);
  if (std::string(kinds).find(kind_of(a)) == std::string::npos)
    throw InvalidInput("expected " + std::string(kind_text) + " values, got dtype " + dtype_text(a), what);
  return py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(a);
}

}  // namespace

Mat4 affine_from(const py::handle& h, const char* what) {
  const py::array a = as_array(h, what);
  if (a.ndim() != 2 || a.shape(0) != 4 || a.shape(1) != 4)
    throw InvalidInput("expected a 4×4 index→world matrix (mm), got shape " + shape_text(a), what);
  if (!is_real(kind_of(a))) throw InvalidInput("expected real values, got dtype " + dtype_text(a), what);
  const auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  Mat4 m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = d.at(r, c);
  if (!m.allFinite()) throw InvalidInput("the affine has a non-finite entry", what);
  if (m(3, 0) != 0 || m(3, 1) != 0 || m(3, 2) != 0 || m(3, 3) != 1)
    throw InvalidInput("the affine's last row must be (0, 0, 0, 1)", what);
  return m;
}

py::array_t<double> affine_to_numpy(const Mat4& m) {
  py::array_t<double> a({4, 4});
  auto w = a.mutable_unchecked<2>();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) w(r, c) = m(r, c);
  return a;
}

ImageVolume image_from(const py::handle& h, const Mat4& affine, const char* what) {
  const py::array a = as_array(h, what);
  const Index3 dims = volume_dims(a, what);
  if (!is_real(kind_of(a))) throw InvalidInput("expected real grey levels, got dtype " + dtype_text(a), what);
  Grid grid;
  try {
    grid = Grid(dims, affine);
  } catch (const Error& e) {
    e.reraise_as("affine");
  }
  ImageVolume v;
  v.grid = grid;
  if (kind_of(a) == 'f' && a.dtype().itemsize() == 4) {
    const auto f = py::array_t<float, py::array::f_style | py::array::forcecast>::ensure(a);
    v.data.assign(f.data(), f.data() + f.size());
    return v;
  }
  const auto d = py::array_t<double, py::array::f_style | py::array::forcecast>::ensure(a);
  v.data.resize(std::size_t(d.size()));
  const double* src = d.data();
  constexpr double fmax = std::numeric_limits<float>::max();
  for (std::size_t i = 0; i < v.data.size(); ++i) {
    if (std::isfinite(src[i]) && std::abs(src[i]) > fmax) {
      const Index3 ijk = grid.index3(std::int64_t(i));
      throw InvalidInput("voxel (" + std::to_string(ijk[0]) + ", " + std::to_string(ijk[1]) + ", " +
                             std::to_string(ijk[2]) + ") holds " + std::to_string(src[i]) +
                             ", beyond float32",
                         what);
    }
    v.data[i] = float(src[i]);
  }
  return v;
}

LabelVolume labels_from(const py::handle& h, const Mat4& affine, const char* what) {
  const py::array a = as_array(h, what);
  const Index3 dims = volume_dims(a, what);
  const char k = kind_of(a);
  if (!(is_real(k) || k == 'b'))
    throw InvalidInput("expected integer labels, got dtype " + dtype_text(a), what);
  Grid grid;
  try {
    grid = Grid(dims, affine);
  } catch (const Error& e) {
    e.reraise_as("affine");
  }
  LabelVolume v;
  v.grid = grid;
  v.data.resize(std::size_t(grid.size()));
  auto bad = [&](std::size_t i, const std::string& value, const char* why) {
    const Index3 ijk = grid.index3(std::int64_t(i));
    throw InvalidInput("voxel (" + std::to_string(ijk[0]) + ", " + std::to_string(ijk[1]) + ", " +
                           std::to_string(ijk[2]) + ") holds " + value + ", " + why,
                       what);
  };
  constexpr double lo = std::numeric_limits<std::int32_t>::min(),
                   hi = std::numeric_limits<std::int32_t>::max();
  if (k == 'f') {
    const auto d = py::array_t<double, py::array::f_style | py::array::forcecast>::ensure(a);
    for (std::size_t i = 0; i < v.data.size(); ++i) {
      const double x = d.data()[i];
      if (!(x == std::floor(x))) bad(i, std::to_string(x), "not an integer label");
      if (x < lo || x > hi) bad(i, std::to_string(x), "beyond int32");
      v.data[i] = std::int32_t(x);
    }
  } else if (k == 'u' && a.dtype().itemsize() == 8) {
    const auto d = py::array_t<std::uint64_t, py::array::f_style | py::array::forcecast>::ensure(a);
    for (std::size_t i = 0; i < v.data.size(); ++i) {
      if (d.data()[i] > std::uint64_t(hi)) bad(i, std::to_string(d.data()[i]), "beyond int32");
      v.data[i] = std::int32_t(d.data()[i]);
    }
  } else {
    const auto d = py::array_t<std::int64_t, py::array::f_style | py::array::forcecast>::ensure(a);
    for (std::size_t i = 0; i < v.data.size(); ++i) {
      const std::int64_t x = d.data()[i];
      if (x < std::int64_t(lo) || x > std::int64_t(hi)) bad(i, std::to_string(x), "beyond int32");
      v.data[i] = std::int32_t(x);
    }
  }
  return v;
}

py::array image_to_numpy(ImageVolume&& v) {
  return owned_volume(std::move(v.data), v.grid.dims());
}
py::array labels_to_numpy(LabelVolume&& v) {
  return owned_volume(std::move(v.data), v.grid.dims());
}
py::array bytes_to_numpy(Volume<std::uint8_t>&& v) {
  return owned_volume(std::move(v.data), v.grid.dims());
}

void require_mask(const LabelVolume& labels, const char* role) {
  try {
    require_label_map(labels);
  } catch (const Error& e) {
    e.reraise_as(role);
  }
}

std::shared_ptr<Mesh> mesh_from(const py::handle& vh, const py::handle& fh) {
  const auto V = rows3<double>(vh, "vertices", "fiu", "real");
  const auto F = rows3<std::int64_t>(fh, "faces", "iu", "integer");
  const py::ssize_t n = V.shape(0), m = F.shape(0);
  if (n == 0) throw InvalidInput("no vertices", "vertices");
  if (m == 0) throw InvalidInput("no faces", "faces");
  auto mesh = std::make_shared<Mesh>();
  mesh->reserve(Mesh::size_type(n), Mesh::size_type(3 * m / 2 + 3), Mesh::size_type(m));
  const double* v = V.data();
  for (py::ssize_t i = 0; i < n; ++i) {
    const double x = v[3 * i], y = v[3 * i + 1], z = v[3 * i + 2];
    if (!(std::isfinite(x) && std::isfinite(y) && std::isfinite(z)))
      throw InvalidInput("row " + std::to_string(i) + " is not finite", "vertices");
    mesh->add_vertex(Point3(x, y, z));
  }
  const std::int64_t* f = F.data();
  for (py::ssize_t r = 0; r < m; ++r) {
    std::array<VertexIndex, 3> c;
    for (int k = 0; k < 3; ++k) {
      const std::int64_t x = f[3 * r + k];
      if (x < 0 || x >= n)
        throw InvalidInput("row " + std::to_string(r) + " refers to vertex " + std::to_string(x) +
                               ", outside 0.." + std::to_string(n - 1),
                           "faces");
      c[std::size_t(k)] = VertexIndex(Mesh::size_type(x));
    }
    if (c[0] == c[1] || c[1] == c[2] || c[0] == c[2])
      throw InvalidInput("row " + std::to_string(r) + " repeats a vertex", "faces");
    if (mesh->add_face(c[0], c[1], c[2]) == Mesh::null_face())
      throw InvalidInput(
          "row " + std::to_string(r) +
              " cannot join the others: an edge of three faces, two faces running along an edge "
              "in the same direction (inconsistent orientation), or a non-manifold vertex",
          "faces");
  }
  return mesh;
}

namespace {
// Compact vertex numbering (index order, removed vertices skipped).
std::vector<std::int64_t> compact_index(const Mesh& mesh) {
  std::vector<std::int64_t> id(mesh.num_vertices() + mesh.number_of_removed_vertices(), -1);
  std::int64_t next = 0;
  for (const VertexIndex v : mesh.vertices()) id[std::size_t(v)] = next++;
  return id;
}
}  // namespace

py::tuple mesh_to_numpy(const Mesh& mesh) {
  const std::vector<std::int64_t> id = compact_index(mesh);
  py::array_t<double> V({py::ssize_t(mesh.number_of_vertices()), py::ssize_t(3)});
  double* v = V.mutable_data();
  for (const VertexIndex x : mesh.vertices()) {
    const Point3& p = mesh.point(x);
    const std::size_t i = std::size_t(id[std::size_t(x)]);
    v[3 * i] = p.x();
    v[3 * i + 1] = p.y();
    v[3 * i + 2] = p.z();
  }
  py::array_t<std::int64_t> F({py::ssize_t(mesh.number_of_faces()), py::ssize_t(3)});
  std::int64_t* f = F.mutable_data();
  std::size_t r = 0;
  for (const FaceIndex face : mesh.faces()) {
    int k = 0;
    for (const VertexIndex x : vertices_around_face(mesh.halfedge(face), mesh)) {
      if (k == 3) throw InvalidInput("face " + std::to_string(r) + " is not a triangle", "mesh");
      f[3 * r + std::size_t(k++)] = id[std::size_t(x)];
    }
    if (k != 3) throw InvalidInput("face " + std::to_string(r) + " is not a triangle", "mesh");
    ++r;
  }
  return py::make_tuple(V, F);
}

namespace {
template <class T>
bool export_scalar(py::dict& out, const Mesh& mesh, const std::string& name,
                   const std::vector<std::int64_t>& id) {
  const auto found = mesh.property_map<VertexIndex, T>(name);
  if (!found.second) return false;
  py::array_t<T> a(py::ssize_t(mesh.number_of_vertices()));
  T* w = a.mutable_data();
  for (const VertexIndex v : mesh.vertices()) w[id[std::size_t(v)]] = found.first[v];
  out[py::str(name.substr(2))] = a;
  return true;
}
}  // namespace

py::dict vertex_properties(const Mesh& mesh) {
  const std::vector<std::int64_t> id = compact_index(mesh);
  py::dict out;
  for (const std::string& name : mesh.properties<VertexIndex>()) {
    if (name == "v:point" || name == "v:connectivity" || name == "v:removed" || name.rfind("v:", 0) != 0)
      continue;
    if (export_scalar<float>(out, mesh, name, id) || export_scalar<double>(out, mesh, name, id) ||
        export_scalar<int>(out, mesh, name, id) || export_scalar<std::uint8_t>(out, mesh, name, id) ||
        export_scalar<std::int64_t>(out, mesh, name, id))
      continue;
    const auto vec = mesh.property_map<VertexIndex, Vector3>(name);
    if (!vec.second) continue;  // a type the module does not export
    py::array_t<double> a({py::ssize_t(mesh.number_of_vertices()), py::ssize_t(3)});
    double* w = a.mutable_data();
    for (const VertexIndex v : mesh.vertices())
      for (int k = 0; k < 3; ++k) w[3 * id[std::size_t(v)] + k] = vec.first[v][k];
    out[py::str(name.substr(2))] = a;
  }
  return out;
}

py::dict mesh_dict(const Mesh& mesh) {
  py::dict d;
  const py::tuple vf = mesh_to_numpy(mesh);
  d["vertices"] = vf[0];
  d["faces"] = vf[1];
  for (const auto& item : vertex_properties(mesh)) d[item.first] = item.second;
  return d;
}

std::vector<Vec3> points_from(const py::handle& h, const char* what) {
  const auto P = rows3<double>(h, what, "fiu", "real");
  std::vector<Vec3> out(std::size_t(P.shape(0)));
  const double* p = P.data();
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i] = Vec3(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
    if (!out[i].allFinite()) throw InvalidInput("row " + std::to_string(i) + " is not finite", what);
  }
  return out;
}

std::vector<double> values_from(const py::handle& h, const char* what, bool finite) {
  const py::array a = as_array(h, what);
  if (a.ndim() != 1) throw InvalidInput("expected a 1-D array, got shape " + shape_text(a), what);
  if (!is_real(kind_of(a))) throw InvalidInput("expected real values, got dtype " + dtype_text(a), what);
  const auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  std::vector<double> out(d.data(), d.data() + d.size());
  if (finite)
    for (std::size_t i = 0; i < out.size(); ++i)
      if (!std::isfinite(out[i])) throw InvalidInput("element " + std::to_string(i) + " is not finite", what);
  return out;
}

py::array_t<double> to_numpy(const std::vector<double>& v) {
  py::array_t<double> a(py::ssize_t(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

py::array_t<double> vec3_to_numpy(const Vec3& v) {
  py::array_t<double> a(3);
  for (int k = 0; k < 3; ++k) a.mutable_data()[k] = v[k];
  return a;
}

Vec3 vec3_from(const py::handle& h, const char* what) {
  const std::vector<double> v = values_from(h, what, true);
  if (v.size() != 3) throw InvalidInput("expected 3 coordinates (mm), got " + std::to_string(v.size()), what);
  return Vec3(v[0], v[1], v[2]);
}

std::vector<int> label_list(const py::handle& h, const char* what) {
  std::vector<int> out;
  if (h.is_none()) return out;
  if (py::isinstance<py::int_>(h)) return {h.cast<int>()};
  try {
    for (const auto& x : h) {
      if (py::isinstance<py::bool_>(x) || !py::hasattr(x, "__index__"))
        throw InvalidInput("expected integer labels", what);
      out.push_back(x.cast<int>());
    }
  } catch (const py::error_already_set&) {
    throw InvalidInput("expected an int or a sequence of ints", what);
  } catch (const py::cast_error&) {
    throw InvalidInput("expected labels within int32", what);
  }
  return out;
}

Work::Work(const std::optional<int>& threads) {
  if (threads) {
    if (*threads < 1) throw InvalidOption("must be ≥ 1 (None: every hardware thread)", "threads");
    limit_.emplace(*threads);
  }
  release_.emplace();
}

Work::~Work() = default;

py::list strings(const std::vector<std::string>& v) {
  py::list l;
  for (const auto& s : v) l.append(s);
  return l;
}

}  // namespace osteomap::python
