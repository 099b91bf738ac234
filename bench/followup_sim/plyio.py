"""Minimal PLY reader (ascii header, binary little-endian or big-endian body) for the follow-up simulator and
its evaluation: vertex properties of any scalar type, faces as a list property. No dependency beyond numpy."""
import numpy as np

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def read_ply(path):
    """Returns (vertex_props: dict name -> 1-D array, faces: (F, 3) int array or None)."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header")
    end = data.index(b"\n", end) + 1
    header = data[:end].decode("ascii", "replace").splitlines()
    fmt = None
    elements = []  # (name, count, [(prop, type) | ("list", count_type, item_type, prop)])
    for line in header:
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "format":
            fmt = tok[1]
        elif tok[0] == "element":
            elements.append((tok[1], int(tok[2]), []))
        elif tok[0] == "property":
            if tok[1] == "list":
                elements[-1][2].append(("list", tok[2], tok[3], tok[4]))
            else:
                elements[-1][2].append((tok[2], tok[1]))
    if fmt not in ("binary_little_endian", "binary_big_endian"):
        raise ValueError(f"{path}: PLY format {fmt!r} not supported (binary only)")
    bo = "<" if fmt == "binary_little_endian" else ">"
    pos = end
    verts, faces = {}, None
    for name, count, props in elements:
        if all(p[0] != "list" for p in props):
            dt = np.dtype([(p[0], bo + _TYPES[p[1]]) for p in props])
            arr = np.frombuffer(data, dtype=dt, count=count, offset=pos)
            pos += dt.itemsize * count
            if name == "vertex":
                verts = {p[0]: np.array(arr[p[0]]) for p in props}
            continue
        if len(props) != 1:
            raise ValueError(f"{path}: element {name} mixes a list with other properties")
        _, ct, it, pname = props[0]
        ct, it = np.dtype(bo + _TYPES[ct]), np.dtype(bo + _TYPES[it])
        # Fast path: every list has 3 items (triangle meshes).
        first = int(np.frombuffer(data, dtype=ct, count=1, offset=pos)[0])
        rec = np.dtype([("n", ct), ("v", it, (first,))])
        arr = np.frombuffer(data, dtype=rec, count=count, offset=pos)
        if not np.all(arr["n"] == first):
            raise ValueError(f"{path}: element {name} is not all {first}-gons")
        pos += rec.itemsize * count
        if name == "face":
            faces = np.array(arr["v"], dtype=np.int64)
    return verts, faces


def read_mesh(path):
    """Vertices (V, 3) float64 and triangles (F, 3) int64 of a PLY file."""
    v, f = read_ply(path)
    return np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64), f
