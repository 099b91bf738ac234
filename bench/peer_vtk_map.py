#!/usr/bin/python3
"""Peer comparison of `osteomap map` with the same mapping done with VTK + SciPy.

osteomap: `osteomap map --image CT --labels MASK --only L --criteria euclidean,internal,external
--inside exact --format ply --out OUT`, timed as a whole (wall clock of the command) and per phase (from the
time stamps of its progress lines on stderr: reading, surface extraction, mapping + writing).

Peer, on the surface osteomap wrote (OUT/<bone>.ply, read here with numpy):
  1. vtkSelectEnclosedPoints classifies the voxel centres within --band voxels of the label's boundary
     (world mm through the NIfTI affine, via nibabel) as inside / outside the surface;
  2. scipy cKDTree finds, for every vertex, the nearest voxel centre among the inside ones (internal), the
     outside ones (external) and all of them (euclidean), within osteomap's search radius (5 mm).
Then the voxel picked for each vertex is compared with osteomap's v:voxel_internal / v:voxel_external /
v:voxel_euclidean, and VTK's inside/outside with the mask (osteomap's surfaces enclose exactly the label's
voxel centres, so mask membership is osteomap's inside test at every voxel centre).

Equidistant voxel centres are common (marching-cubes vertices sit on grid edges): osteomap takes the lowest
linear index among centres whose squared distances agree to a relative 1e-10. The differences are counted
twice: as cKDTree returns them (k = 1, arbitrary among ties) and with osteomap's tie rule applied to the
peer's candidates (the fair count).

Default input: `osteomap phantom spine --spacing 1,1,1` in a temporary folder, label 22 (L3).
Needs Debian's python3-vtk9, python3-scipy, python3-nibabel, python3-numpy; run with /usr/bin/python3.
"""
import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

import nibabel as nib
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
import vtk
from vtk.util import numpy_support

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "<i2", "ushort": "<u2", "int": "<i4", "uint": "<u4",
             "float": "<f4", "double": "<f8", "int8": "i1", "uint8": "u1", "int16": "<i2", "uint16": "<u2",
             "int32": "<i4", "uint32": "<u4", "float32": "<f4", "float64": "<f8"}


def find_osteomap(explicit):
    for cand in [explicit, os.environ.get("OSTEOMAP")] + [os.path.join(ROOT, b, "osteomap")
                                                          for b in ("build", "build-map")]:
        if cand and os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    sys.exit("peer_vtk_map: osteomap executable not found (give --osteomap PATH or set $OSTEOMAP)")


def read_ply(path):
    """Binary little-endian PLY as written by osteomap: vertex records (x, y, z doubles, then scalar
    properties), then triangles as (uchar count, int indices). Returns (vertex record array, faces n×3)."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if header[0] != "ply" or header[1] != "format binary_little_endian 1.0":
        raise ValueError(f"{path}: not a binary little-endian PLY")
    elements, current = [], None
    for line in header[2:]:
        w = line.split()
        if w[0] == "element":
            current = {"name": w[1], "count": int(w[2]), "props": []}
            elements.append(current)
        elif w[0] == "property":
            current["props"].append(w[1:])
    vert, face = elements[0], elements[1]
    assert vert["name"] == "vertex" and face["name"] == "face"
    vdt = np.dtype([(p[1], PLY_TYPES[p[0]]) for p in vert["props"]])
    verts = np.frombuffer(data, dtype=vdt, count=vert["count"], offset=end)
    lst = face["props"][0]
    assert lst[0] == "list", "faces must be a list property"
    fdt = np.dtype([("n", PLY_TYPES[lst[1]]), ("v", PLY_TYPES[lst[2]], (3,))])
    faces = np.frombuffer(data, dtype=fdt, count=face["count"], offset=end + verts.nbytes)
    if not np.all(faces["n"] == 3):
        raise ValueError(f"{path}: not a triangle mesh")
    return verts, faces["v"].astype(np.int64)


def run_osteomap(exe, args):
    """Runs osteomap; returns (wall seconds, {phase: seconds}) with the phases cut at its progress lines."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([exe] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stamps = []
    for line in proc.stderr:
        stamps.append((time.perf_counter() - t0, line.rstrip()))
    out = proc.stdout.read()
    rc = proc.wait()
    wall = time.perf_counter() - t0
    if rc != 0:
        sys.exit(f"peer_vtk_map: osteomap failed ({rc}):\n" + "\n".join(s for _, s in stamps) + out)
    phases = {}
    t_extract = next((t for t, s in stamps if "extracting surfaces" in s), None)
    t_map = next((t for t, s in stamps if s.startswith("osteomap: mapping")), None)
    if t_extract is not None and t_map is not None:
        phases = {"start + read": t_extract, "extract": t_map - t_extract, "map + write": wall - t_map}
    return wall, phases


def polydata(points, faces):
    pts = vtk.vtkPoints()
    pts.SetData(numpy_support.numpy_to_vtk(np.ascontiguousarray(points, dtype=np.float64), deep=True))
    cells = vtk.vtkCellArray()
    offsets = numpy_support.numpy_to_vtkIdTypeArray(np.arange(0, 3 * len(faces) + 1, 3, dtype=np.int64), deep=True)
    conn = numpy_support.numpy_to_vtkIdTypeArray(np.ascontiguousarray(faces.ravel(), dtype=np.int64), deep=True)
    cells.SetData(offsets, conn)
    pd = vtk.vtkPolyData()
    pd.SetPoints(pts)
    pd.SetPolys(cells)
    return pd


def nearest_with_ties(tree, cand_lin, queries, radius, k=8):
    """Nearest candidate per query within radius: (as cKDTree gives it, with osteomap's tie rule).
    −1 where none. Distances are recomputed here in float64 from the query and the candidate points."""
    k = min(k, tree.n)
    d, idx = tree.query(queries, k=k, distance_upper_bound=radius)
    d = d.reshape(len(queries), k)
    idx = idx.reshape(len(queries), k)
    valid = np.isfinite(d)
    raw = np.where(valid[:, 0], cand_lin[np.minimum(idx[:, 0], tree.n - 1)], -1)
    safe = np.minimum(idx, tree.n - 1)
    pts = tree.data[safe]
    d2 = np.where(valid, ((pts - queries[:, None, :]) ** 2).sum(axis=2), np.inf)
    dmin = d2.min(axis=1, keepdims=True)
    tie = valid & (d2 <= dmin + 1e-10 * dmin)
    lin = np.where(tie, cand_lin[safe], np.iinfo(np.int64).max)
    tied = lin.min(axis=1)
    tied = np.where(np.isfinite(dmin[:, 0]), tied, -1)
    n_ties = tie.sum(axis=1)
    return raw, tied, n_ties


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ct", help="CT (NIfTI); default: a generated spine phantom")
    ap.add_argument("--mask", help="label mask on the CT's grid")
    ap.add_argument("--label", type=int, default=22, help="label to map (default 22 = L3 of the phantom)")
    ap.add_argument("--osteomap", help="osteomap executable (default: $OSTEOMAP, build/ or build-map/)")
    ap.add_argument("--threads", type=int, default=0, help="osteomap --threads (0 = all cores)")
    ap.add_argument("--band", type=int, default=3, help="voxel centres within this many voxels of the label's "
                                                        "boundary are classified by VTK (default 3)")
    ap.add_argument("--tolerance", type=float, default=1e-6,
                    help="vtkSelectEnclosedPoints tolerance, fraction of the bounding-box diagonal")
    ap.add_argument("--radius", type=float, default=5.0, help="search radius, mm (osteomap's default 5)")
    ap.add_argument("--keep", help="keep the work folder here instead of a temporary one")
    a = ap.parse_args()
    exe = find_osteomap(a.osteomap)
    work = a.keep or tempfile.mkdtemp(prefix="osteomap_peer_vtk_")
    os.makedirs(work, exist_ok=True)
    try:
        if not a.ct:
            t = time.perf_counter()
            subprocess.run([exe, "--quiet", "phantom", "spine", "--spacing", "1,1,1", "--out",
                            os.path.join(work, "phantom")], check=True, stdout=subprocess.DEVNULL)
            print(f"generated the spine phantom (1 mm) in {time.perf_counter() - t:.1f} s")
            a.ct = os.path.join(work, "phantom", "phantom_ct.nii.gz")
            a.mask = os.path.join(work, "phantom", "phantom_seg-vert_msk.nii.gz")
        elif not a.mask:
            sys.exit("peer_vtk_map: --ct needs --mask")
        out = os.path.join(work, "map")
        shutil.rmtree(out, ignore_errors=True)
        args = ["--threads", str(a.threads), "map", "--image", a.ct, "--labels", a.mask, "--only", str(a.label),
                "--criteria", "euclidean,internal,external", "--inside", "exact", "--format", "ply",
                "--radius", str(a.radius), "--out", out]
        runs = [run_osteomap(exe, args) for _ in range(2)]  # the better of two, as for the benches
        t_osteomap, phases = min(runs, key=lambda r: r[0])
        plys = [f for f in os.listdir(out) if f.endswith(".ply")]
        assert len(plys) == 1, plys
        verts, faces = read_ply(os.path.join(out, plys[0]))
        P = np.stack([verts["x"], verts["y"], verts["z"]], axis=1).astype(np.float64)
        ours = {c: verts["voxel_" + c].astype(np.int64) for c in ("internal", "external", "euclidean")}

        # --- peer: inputs (not timed as mapping: osteomap's figure includes its own reading and extraction)
        t = time.perf_counter()
        img = nib.load(a.mask)
        mask = np.asanyarray(img.dataobj)
        mask = (np.rint(mask).astype(np.int64) == a.label) if mask.dtype.kind == "f" else (mask == a.label)
        t_read = time.perf_counter() - t
        t = time.perf_counter()
        A = img.affine
        nx, ny, nz = mask.shape[:3]
        # The band, computed on the label's bounding box grown by band + 1 voxels (clipped to the image).
        nzi = [np.flatnonzero(mask.any(axis=tuple(x for x in range(3) if x != d))) for d in range(3)]
        lo = [max(0, int(v[0]) - a.band - 1) for v in nzi]
        hi = [min(n, int(v[-1]) + a.band + 2) for v, n in zip(nzi, (nx, ny, nz))]
        sub = mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
        band = ndimage.binary_dilation(sub, iterations=a.band) & ~ndimage.binary_erosion(
            sub, iterations=a.band, border_value=0)
        ijk = np.argwhere(band) + np.array(lo)
        lin = ijk[:, 0] + nx * (ijk[:, 1] + ny * ijk[:, 2])
        world = ijk @ A[:3, :3].T + A[:3, 3]
        in_mask = mask[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
        # Only the vertices osteomap maps (inside the image): index coordinates within half a voxel.
        u = (P - A[:3, 3]) @ np.linalg.inv(A[:3, :3]).T
        in_image = np.all((u >= -0.5) & (u <= np.array([nx, ny, nz]) - 0.5), axis=1)
        t_band = time.perf_counter() - t

        # --- peer: vtkSelectEnclosedPoints
        t = time.perf_counter()
        surf = polydata(P, faces)
        pts = vtk.vtkPoints()
        pts.SetData(numpy_support.numpy_to_vtk(np.ascontiguousarray(world), deep=True))
        query = vtk.vtkPolyData()
        query.SetPoints(pts)
        sel = vtk.vtkSelectEnclosedPoints()
        sel.SetInputData(query)
        sel.SetSurfaceData(surf)
        sel.SetTolerance(a.tolerance)
        sel.CheckSurfaceOn()
        sel.Update()
        inside_vtk = numpy_support.vtk_to_numpy(sel.GetOutput().GetPointData().GetArray("SelectedPoints")) > 0
        t_select = time.perf_counter() - t

        # --- peer: nearest voxel centre among inside / outside / all
        t = time.perf_counter()
        result = {}
        for crit, sub in (("internal", inside_vtk), ("external", ~inside_vtk),
                          ("euclidean", np.ones_like(inside_vtk))):
            tree = cKDTree(world[sub])
            result[crit] = nearest_with_ties(tree, lin[sub], P, a.radius)
        t_nearest = time.perf_counter() - t

        # --- report
        n = len(P)
        print(f"input: {a.ct}\n       {a.mask}, label {a.label}: {int(mask.sum())} voxels, grid {nx}x{ny}x{nz}, "
              f"spacing {np.round(np.linalg.norm(A[:3, :3], axis=0), 4).tolist()} mm")
        print(f"surface: {n} vertices, {len(faces)} faces ({int(in_image.sum())} vertices inside the image); "
              f"{len(world)} voxel centres within {a.band} voxels of the boundary")
        print(f"osteomap map (--threads {a.threads}, wall clock of the command, better of 2): {t_osteomap:.3f} s" +
              ("  [" + ", ".join(f"{k} {v:.3f} s" for k, v in phases.items()) + "]" if phases else ""))
        t_vtk = t_select + t_nearest
        print(f"VTK + SciPy: {t_vtk:.3f} s = vtkSelectEnclosedPoints {t_select:.3f} s + cKDTree nearest "
              f"{t_nearest:.3f} s   (not counted: nibabel read of the mask {t_read:.3f} s, band {t_band:.3f} s)")
        print(f"ratio (VTK + SciPy) / osteomap whole command: {t_vtk / t_osteomap:.2f}" +
              (f";  / osteomap map + write phase: {t_vtk / phases['map + write']:.2f}" if phases else ""))
        wrong_in = int(np.sum(inside_vtk & ~in_mask))
        wrong_out = int(np.sum(~inside_vtk & in_mask))
        print(f"inside test: vtkSelectEnclosedPoints differs from the mask (= osteomap's exact test) at "
              f"{wrong_in + wrong_out} of {len(world)} voxel centres ({wrong_out} label voxels called outside, "
              f"{wrong_in} others called inside); tolerance {a.tolerance:g}")
        print(f"nearest voxel per vertex, {int(in_image.sum())} vertices compared with osteomap's v:voxel_<criterion>:")
        print(f"  {'criterion':10s} {'differ (cKDTree k=1)':>21s} {'differ (tie rule)':>18s} {'tied vertices':>14s}")
        for crit in ("internal", "external", "euclidean"):
            raw, tied, n_ties = result[crit]
            o = ours[crit]
            d_raw = int(np.sum((raw != o) & in_image))
            d_tie = int(np.sum((tied != o) & in_image))
            n_tied = int(np.sum((n_ties > 1) & in_image))
            print(f"  {crit:10s} {d_raw:21d} {d_tie:18d} {n_tied:14d}")
        return 0
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
