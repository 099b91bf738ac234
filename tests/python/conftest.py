"""Fixtures of the Python module's tests: the osteomap program (OSTEOMAP_EXE) and phantoms written by it once
per test session, so that the module's results can be compared with the command line's files."""
import os
import subprocess
import sys

import numpy as np
import pytest

import osteomap


@pytest.fixture(scope="session")
def exe():
    path = os.environ.get("OSTEOMAP_EXE")
    if not path or not os.path.exists(path):
        pytest.skip("OSTEOMAP_EXE (the osteomap program) not set")
    return path


def run(exe, *args):
    r = subprocess.run([exe, *args], capture_output=True, text=True)
    assert r.returncode == 0, f"osteomap {' '.join(args)} failed ({r.returncode}): {r.stderr}"
    return r


@pytest.fixture(scope="session")
def spine_dir(exe, tmp_path_factory):
    d = tmp_path_factory.mktemp("spine")
    run(exe, "phantom", "spine", "--out", str(d / "ph"))
    return d


@pytest.fixture(scope="session")
def spine_files(spine_dir):
    ph = spine_dir / "ph"
    return {"image": str(ph / "phantom_ct.nii.gz"), "labels": str(ph / "phantom_seg-vert_msk.nii.gz")}


@pytest.fixture(scope="session")
def spine_case(spine_files):
    image, affine, _ = osteomap.read_image(spine_files["image"])
    labels, affine_l, _ = osteomap.read_labels(spine_files["labels"])
    assert np.array_equal(affine, affine_l)
    return image, labels, affine


WRIST_SPACING = "0.6,0.6,1.2"  # coarser than the default 0.4,0.4,0.8: the same code, a few times faster


@pytest.fixture(scope="session")
def wrist_dir(exe, tmp_path_factory):
    d = tmp_path_factory.mktemp("wrist")
    run(exe, "phantom", "wrist", "--out", str(d / "ph"), "--spacing", WRIST_SPACING)
    return d


def read_ply(path):
    """An independent reader of the binary little-endian PLY files osteomap writes: {name: array}."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[1] == "format binary_little_endian 1.0", header[1]
    types = {"double": "<f8", "float": "<f4", "int": "<i4", "uchar": "u1"}
    fields, elements, current = [], {}, None
    for line in header:
        t = line.split()
        if t[0] == "element":
            current = t[1]
            elements[current] = int(t[2])
        elif t[0] == "property" and current == "vertex":
            fields.append((t[2], types[t[1]]))
        elif t[0] == "property" and current == "face":
            assert t[1:4] == ["list", "uchar", "int"], line
    nv, nf = elements["vertex"], elements["face"]
    vertex = np.frombuffer(data, dtype=np.dtype(fields), count=nv, offset=end)
    face = np.frombuffer(data, dtype=np.dtype([("n", "u1"), ("v", "<i4", 3)]), count=nf,
                         offset=end + vertex.nbytes)
    assert np.all(face["n"] == 3)
    out = {"vertices": np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1),
           "faces": face["v"].astype(np.int64)}
    names = [n for n, _ in fields if n not in ("x", "y", "z")]
    normals = {"nx", "ny", "nz"} <= set(names)
    for n in names:
        if normals and n in ("nx", "ny", "nz"):
            continue
        out[n] = vertex[n].copy()
    if normals:
        out["normal_out"] = np.stack([vertex["nx"], vertex["ny"], vertex["nz"]], axis=1)
    return out


def same(a, b):
    """Bit-identical arrays (NaN equal to NaN)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    return a.tobytes() == b.tobytes()
