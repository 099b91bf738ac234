"""NIfTI and mesh files through the module: the command line's rules, arrays indexed [i, j, k]."""
import numpy as np
import pytest

import osteomap
from conftest import read_ply, same


def test_image_round_trip_keeps_index_order_and_affine(tmp_path):
    rng = np.random.default_rng(3)
    image = rng.normal(size=(5, 4, 3)).astype(np.float32)
    affine = np.array([[0.5, 0, 0, -10], [0, 0.75, 0, 20], [0, 0, 2.0, 5.5], [0, 0, 0, 1]])
    path = str(tmp_path / "a.nii.gz")
    osteomap.write_image(path, image, affine)
    back, back_affine, info = osteomap.read_image(path)
    assert back.shape == (5, 4, 3) and back.dtype == np.float32
    assert same(back, image)  # float32 written as FLOAT32: exact
    assert np.array_equal(back_affine, affine)  # entries that are float32 numbers survive exactly
    assert info["affine_source"] == "sform" and info["datatype"] == "FLOAT32"
    assert info["spatial_units"] == "mm"
    # [i, j, k] indexing whatever the memory order of the input
    osteomap.write_image(path, np.ascontiguousarray(image), affine)
    assert same(osteomap.read_image(path)[0], image)
    assert osteomap.read_image(path)[0][4, 3, 2] == image[4, 3, 2]


def test_labels_round_trip_and_integer_valued_floats(tmp_path):
    labels = np.zeros((6, 5, 4), dtype=np.int32)
    labels[1:3, 1:4, 1:3] = 7
    labels[4, 4, 3] = 300
    affine = np.diag([1.0, 1.0, 1.0, 1.0])
    path = str(tmp_path / "m.nii")
    osteomap.write_labels(path, labels.astype(np.float64), affine)  # floats holding integers are labels
    back, _, warnings = osteomap.read_labels(path)
    assert back.dtype == np.int32 and same(back, labels) and warnings == []
    with pytest.raises(osteomap.InvalidInput, match="not an integer label"):
        osteomap.write_labels(path, labels + 0.5, affine)


def test_spine_phantom_equals_the_command_lines_files(spine_dir, spine_case):
    image, labels, affine = spine_case
    p = osteomap.spine_phantom()
    assert same(p["image"], image)
    assert same(p["labels"], labels)
    # NIfTI-1 stores the affine in float32: the file holds the phantom's affine rounded to float32
    assert np.array_equal(p["affine"].astype(np.float32), affine.astype(np.float32))
    regions, _, _ = osteomap.read_labels(str(spine_dir / "ph" / "phantom_seg-regions_msk.nii.gz"))
    assert same(p["regions"].astype(np.int32), regions)
    names = [v["name"] for v in p["truth"]["vertebrae"]]
    assert names == ["L1", "L2", "L3", "L4", "L5"]


def test_mesh_round_trip_through_ply(tmp_path, spine_case):
    _, labels, affine = spine_case
    s = osteomap.extract_surfaces(labels, affine, only=22)[22]
    path = str(tmp_path / "l3.ply")
    osteomap.write_mesh(path, s["vertices"], s["faces"])
    independent = read_ply(path)
    assert same(independent["vertices"], s["vertices"]) and same(independent["faces"], s["faces"])
    again = osteomap.read_mesh(path)
    assert same(again["vertices"], s["vertices"]) and same(again["faces"], s["faces"])
