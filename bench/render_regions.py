#!/usr/bin/python3
"""Offscreen PNG views of osteomap meshes coloured by their `v:region` (0 body red, 1 arch green, 2 processes
blue, -1 grey), for checking regions by eye on real data without a reference.

    xvfb-run -a /usr/bin/python3 bench/render_regions.py OUT.png A.ply [B.ply ...]

One row per mesh, three views (from +z, from -y, from +x: superior, posterior, right for a RAS scan). Needs
Debian's python3-vtk9 and python3-numpy; reads binary little-endian PLY as osteomap writes it (double x, y, z,
then the float/int vertex properties, triangles). Meshes come from `osteomap spine` (meshes/<name>.ply) or
`OSTEOMAP_EVAL_MESHES=DIR ./build/bench/bench_vertebra_regions --evaluate`.
"""
import sys

import numpy as np
import vtk
from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray, vtk_to_numpy

TYPES = {"double": "f8", "float": "f4", "int": "i4", "uchar": "u1", "uint": "u4", "short": "i2", "char": "i1"}
COLOURS = np.array([[220, 60, 60], [60, 160, 60], [60, 90, 220], [200, 200, 200]], np.uint8)


def read_ply(path):
    with open(path, "rb") as f:
        header = []
        while True:
            line = f.readline().decode().strip()
            header.append(line)
            if line == "end_header":
                break
        body = f.read()
    elements, cur = [], None
    for line in header:
        t = line.split()
        if t[0] == "element":
            cur = [t[1], int(t[2]), []]
            elements.append(cur)
        elif t[0] == "property" and t[1] != "list":
            cur[2].append((t[2], "<" + TYPES[t[1]]))
    (_, nv, vprops), (_, nf, _) = elements[0], elements[1]
    v = np.frombuffer(body, dtype=np.dtype(vprops), count=nv)
    off = nv * np.dtype(vprops).itemsize
    faces = np.frombuffer(body, dtype=np.dtype([("n", "u1"), ("i", "<i4", (3,))]), count=nf, offset=off)
    return np.stack([v["x"], v["y"], v["z"]], 1), faces["i"], v


def polydata(xyz, tri, region):
    pts = vtk.vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(xyz), deep=1))
    cells = np.hstack([np.full((len(tri), 1), 3), tri]).astype(np.int64).ravel()
    ca = vtk.vtkCellArray()
    ca.SetCells(len(tri), numpy_to_vtkIdTypeArray(cells, deep=1))
    pd = vtk.vtkPolyData()
    pd.SetPoints(pts)
    pd.SetPolys(ca)
    col = numpy_to_vtk(COLOURS[np.where((region >= 0) & (region <= 2), region, 3)], deep=1)
    pd.GetPointData().SetScalars(col)
    normals = vtk.vtkPolyDataNormals()
    normals.SetInputData(pd)
    normals.Update()
    return normals.GetOutput()


def main():
    out, paths = sys.argv[1], sys.argv[2:]
    views = [((0, 0, 1), (0, 1, 0)), ((0, -1, 0), (0, 0, 1)), ((1, 0, 0), (0, 0, 1))]
    size = 300
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(size * len(views), size * len(paths))
    for row, path in enumerate(paths):
        xyz, tri, v = read_ply(path)
        region = np.asarray(v["region"]).astype(int) if "region" in v.dtype.names else np.full(len(xyz), -1)
        pd = polydata(xyz, tri, region)
        for col, (direction, up) in enumerate(views):
            ren = vtk.vtkRenderer()
            y0 = 1 - (row + 1) / len(paths)
            ren.SetViewport(col / len(views), y0, (col + 1) / len(views), y0 + 1 / len(paths))
            ren.SetBackground(1, 1, 1)
            mapper = vtk.vtkPolyDataMapper()
            mapper.SetInputData(pd)
            mapper.SetColorModeToDirectScalars()
            actor = vtk.vtkActor()
            actor.SetMapper(mapper)
            ren.AddActor(actor)
            ren.ResetCamera()
            cam = ren.GetActiveCamera()
            cam.SetPosition(*(np.array(cam.GetFocalPoint()) + cam.GetDistance() * np.array(direction, float)))
            cam.SetViewUp(*up)
            ren.ResetCamera()
            win.AddRenderer(ren)
    win.Render()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.Update()
    writer = vtk.vtkPNGWriter()
    writer.SetFileName(out)
    writer.SetInputConnection(grab.GetOutputPort())
    writer.Write()


if __name__ == "__main__":
    main()
