"""The module on real anatomy not designed for it (../shared/data, the TotalSegmentator example): the same
arrays as the command line's files. Run by ctest's python_realdata entry, which reports skipped when the data
are absent."""
import csv
import os

import pytest

import osteomap
from conftest import read_ply, run, same

DATA = os.environ.get("OSTEOMAP_SHARED_DATA",
                      os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data"))
TS = os.path.join(DATA, "totalsegmentator")


@pytest.fixture(scope="module")
def ts_files():
    files = {"image": os.path.join(TS, "example_ct.nii.gz"), "labels": os.path.join(TS, "example_ct_vertebrae.nii.gz")}
    if not all(os.path.exists(f) for f in files.values()):
        pytest.skip("skipped: real data ../shared/data/totalsegmentator not found")
    return files


def test_totalsegmentator_spine_equals_osteomap_spine(exe, ts_files, tmp_path):
    out = tmp_path / "spine"
    run(exe, "spine", "--image", ts_files["image"], "--labels", ts_files["labels"], "--convention", "totalseg",
        "--out", str(out), "--format", "ply", "--no-plots")
    image, affine, _ = osteomap.read_image(ts_files["image"])
    labels, _, _ = osteomap.read_labels(ts_files["labels"])
    with pytest.warns(osteomap.OsteomapWarning):  # T11 is cut by the field of view, among others
        r = osteomap.analyse_spine(image, labels, affine, convention="totalseg")
    with open(out / "vertebrae.csv") as f:
        rows = {row["name"]: row for row in csv.DictReader(f)}
    assert sorted(v["name"] for v in r["vertebrae"]) == sorted(rows)
    statuses = {v["name"]: v["status"] for v in r["vertebrae"]}
    assert statuses["T11"] == "truncated"
    for v in r["vertebrae"]:
        row = rows[v["name"]]
        assert row["status"] == (f"{v['status']}: {v['reason']}" if v["reason"] else v["status"])
        cli = read_ply(str(out / "meshes" / f"{v['name']}.ply"))
        for key, array in cli.items():
            assert same(v["mesh"][key], array), (v["name"], key)
        assert v["outlier"]["status"] == row["outlier_status"]


def test_totalsegmentator_map_equals_osteomap_map(exe, ts_files, tmp_path):
    out = tmp_path / "map"
    run(exe, "map", "--image", ts_files["image"], "--labels", ts_files["labels"], "--convention", "totalseg",
        "--out", str(out), "--format", "ply")
    image, affine, _ = osteomap.read_image(ts_files["image"])
    labels, _, _ = osteomap.read_labels(ts_files["labels"])
    r = osteomap.map_surfaces(image, labels, affine, convention="totalseg")
    compared = 0
    for label, s in r.items():
        name = {27: "L5", 28: "L4", 29: "L3", 30: "L2", 31: "L1", 32: "T12", 33: "T11", 26: "S1"}.get(label)
        path = out / f"{name}.ply"
        if name is None or not path.exists():
            continue
        cli = read_ply(str(path))
        for key, array in cli.items():
            assert same(s[key], array), (label, key)
        compared += 1
    assert compared >= 7  # T11 … S1
