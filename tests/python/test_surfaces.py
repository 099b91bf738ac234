"""Surfaces, texture, inside tests and densities: equal to the command line's results, or to an analytic
oracle."""
import math
import threading
import time

import numpy as np
import pytest

import osteomap
from conftest import read_ply, run, same

CUBE_V = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)])
# Outward triangles of the cube [-1, 1]^3 (vertex index = 4·(x>0) + 2·(y>0) + (z>0)).
CUBE_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def test_map_surfaces_equals_osteomap_map(exe, spine_dir, spine_files, spine_case):
    out = spine_dir / "map"
    run(exe, "map", "--image", spine_files["image"], "--labels", spine_files["labels"], "--out", str(out),
        "--format", "ply")
    image, labels, affine = spine_case
    result = osteomap.map_surfaces(image, labels, affine)
    assert sorted(result) == [20, 21, 22, 23, 24]
    for label, s in result.items():
        cli = read_ply(str(out / f"label_{label}.ply"))
        assert sorted(cli) == sorted(k for k in s if k not in ("iso_level", "stats", "warnings", "provenance"))
        for key, array in cli.items():
            assert same(s[key], array), (label, key)
        assert s["provenance"]["inside_method"] == "exact"
        assert s["stats"]["vertices"] == len(s["vertices"])


def test_map_texture_on_extracted_surfaces_equals_map_surfaces(spine_case):
    image, labels, affine = spine_case
    both = osteomap.map_surfaces(image, labels, affine, only=[21])[21]
    s = osteomap.extract_surfaces(labels, affine, only=[21])[21]
    assert same(s["vertices"], both["vertices"]) and same(s["faces"], both["faces"])
    t = osteomap.map_texture(s["vertices"], s["faces"], image, affine)
    for key in t:
        if key != "provenance":
            assert same(t[key], both[key]), key
    # C-ordered and float64 copies of the inputs give the same bytes
    t2 = osteomap.map_texture(s["vertices"].tolist(), s["faces"].astype(np.int32),
                              np.ascontiguousarray(image, dtype=np.float64), affine)
    assert same(t2["hu_external"], t["hu_external"])
    assert t["provenance"]["options"]["criteria"] == ["euclidean", "internal", "external"]


def test_results_do_not_depend_on_the_thread_count(spine_case):
    image, labels, affine = spine_case
    one = osteomap.map_surfaces(image, labels, affine, only=[20, 23], threads=1)
    two = osteomap.map_surfaces(image, labels, affine, only=[20, 23], threads=2)
    for label in (20, 23):
        for key in ("vertices", "faces", "hu_internal", "voxel_external", "map_status"):
            assert same(one[label][key], two[label][key])


def test_the_gil_is_released_during_work(spine_case):
    _, labels, affine = spine_case
    done = []
    worker = threading.Thread(target=lambda: done.append(osteomap.extract_surfaces(labels, affine, threads=1)))
    ticks = 0
    worker.start()
    t0 = time.monotonic()
    while worker.is_alive():
        ticks += 1
        time.sleep(0.001)
    elapsed = time.monotonic() - t0
    worker.join()
    assert done and len(done[0]) == 5
    if elapsed > 0.1:  # the main thread ran while the extraction was in C++
        assert ticks > 10


def test_classify_points_against_the_cube():
    pts = np.array([[0, 0, 0], [0.99, 0.5, -0.5], [1.01, 0, 0], [1.0, 0.2, 0.3], [5, 5, 5]])
    side, w = osteomap.classify_points(CUBE_V, CUBE_F, pts)
    assert w is None
    assert side.tolist() == [1, 1, 0, 2, 0]
    side_w, w = osteomap.classify_points(CUBE_V, CUBE_F, pts[[0, 1, 2, 4]], method="winding")
    assert side_w.tolist() == [1, 1, 0, 0]
    assert w[0] == pytest.approx(1.0, abs=1e-12) and w[3] == pytest.approx(0.0, abs=1e-12)
    # An open cube (the face x = +1 removed): the exact test refuses it, the winding number at the centre is
    # the solid angle of the five faces left over 4π = 5/6.
    open_f = CUBE_F[[0, 1, 4, 5, 6, 7, 8, 9, 10, 11]]
    with pytest.raises(osteomap.TopologyError, match="closed"):
        osteomap.classify_points(CUBE_V, open_f, pts)
    _, w = osteomap.classify_points(CUBE_V, open_f, np.zeros((1, 3)), method="winding")
    assert w[0] == pytest.approx(5 / 6, abs=1e-12)


def test_kernel_density_against_brute_force():
    rng = np.random.default_rng(7)
    values = rng.normal(20.0, 4.0, size=300)
    weights = rng.uniform(0.5, 2.0, size=300)
    h = 1.7
    x = np.linspace(5, 35, 61)
    r = osteomap.kernel_density(values, weights, bandwidth=h, x=x)
    u = (x[:, None] - values[None, :]) / h
    phi = np.exp(-0.5 * u * u) / math.sqrt(2 * math.pi)
    wn = weights / weights.sum()
    f = (phi * wn).sum(axis=1) / h
    df = (-u * phi * wn).sum(axis=1) / h ** 2
    d2f = ((u * u - 1) * phi * wn).sum(axis=1) / h ** 3
    assert r["bandwidth_mm"] == h
    np.testing.assert_allclose(r["f"], f, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(r["df"], df, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(r["d2f"], d2f, rtol=1e-9, atol=1e-14)
    assert r["effective_sample_size"] == pytest.approx(weights.sum() ** 2 / (weights ** 2).sum(), rel=1e-12)
    # a Gaussian density's inflections lie where the brute-force f'' changes sign
    fine = np.linspace(values.min() - 3 * h, values.max() + 3 * h, 20001)
    uf = (fine[:, None] - values[None, :]) / h
    d2 = (((uf * uf - 1) * np.exp(-0.5 * uf * uf)) * wn).sum(axis=1)
    crossings = fine[:-1][np.sign(d2[:-1]) != np.sign(d2[1:])]
    assert len(r["inflection_points"]) == len(crossings)
    np.testing.assert_allclose(r["inflection_points"], crossings, atol=2 * (fine[1] - fine[0]))


def test_functional_regions_equals_the_spine_analysis(spine_case):
    image, labels, affine = spine_case
    spine = osteomap.analyse_spine(image, labels, affine, only=[22], stability=False)
    v = spine["vertebrae"][0]
    mesh = v["mesh"]
    r = osteomap.functional_regions(mesh["vertices"], mesh["faces"], v["centroid_mm"])
    assert same(r["t_mm"], v["thresholds"]["t_mm"])
    assert same(r["dist_centroid_mm"], mesh["dist_centroid_mm"])
    assert r["status"] == v["thresholds"]["status"] == "ok"
    t1, t2 = r["t_mm"][0], r["t_mm"][1]
    d = r["dist_centroid_mm"]
    expected = np.where(d < t1, 0, np.where(d < t2, 1, 2))
    assert np.array_equal(r["region"], expected)
