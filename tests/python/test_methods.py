"""The spine and follow-up analyses, registration and distances: equal to the command line's results, or to
an analytic oracle."""
import csv
import json

import numpy as np
import pytest

import osteomap
from conftest import read_ply, run, same
from test_surfaces import CUBE_F, CUBE_V


def test_analyse_spine_equals_osteomap_spine(exe, spine_dir, spine_files, spine_case):
    out = spine_dir / "spine"
    run(exe, "spine", "--image", spine_files["image"], "--labels", spine_files["labels"], "--out", str(out),
        "--format", "ply", "--no-plots")
    image, labels, affine = spine_case
    r = osteomap.analyse_spine(image, labels, affine)
    with open(out / "vertebrae.csv") as f:
        rows = {int(row["label"]): row for row in csv.DictReader(f)}
    assert [v["label"] for v in r["vertebrae"]] == sorted(rows)
    for v in r["vertebrae"]:
        row = rows[v["label"]]
        assert v["status"] == row["status"] and v["name"] == row["name"]
        cli = read_ply(str(out / "meshes" / f"{v['name']}.ply"))
        assert sorted(cli) == sorted(v["mesh"])
        for key, array in cli.items():
            assert same(v["mesh"][key], array), (v["name"], key)
        for k in range(3):
            assert f"{v['thresholds']['t_mm'][k]:.3f}" == row[f"T{k + 1}_mm"]
        assert f"{v['trabecular']['mean']:.2f}" == row["trabecular_mean"]
        assert v["stability"]["stable"] == (row["stability"] == "stable")
        assert v["outlier"]["status"] == row["outlier_status"]
        assert int(v["outlier"]["outlier"]) == int(row["outlier"])
        assert f"{v['outlier']['score']:.3f}" == row["outlier_score"]
        assert v["outlier"]["reason"] == row["outlier_reason"]


def test_osteoporotic_vertebra_has_the_lower_trabecular_density():
    p = osteomap.spine_phantom(spacing_mm=(1.0, 1.0, 2.0), osteoporotic=["L3"])
    r = osteomap.analyse_spine(p["image"], p["labels"], p["affine"], stability=False)
    density = {v["name"]: v["trabecular"]["mean"] for v in r["vertebrae"]}
    assert density["L3"] == pytest.approx(90.0, abs=15.0)
    for name in ("L1", "L2", "L4", "L5"):
        assert density[name] == pytest.approx(220.0, abs=15.0)
    flagged = {v["name"]: v["outlier"]["outlier"] for v in r["vertebrae"]}
    assert flagged == {"L1": False, "L2": False, "L3": True, "L4": False, "L5": False}


def test_analyse_spine_reference_agreement_with_the_phantom_truth():
    # The phantom's true regions (1 body, 2 arch, 3 processes) as the reference: the phantom's bar (>= 90 %
    # on the healthy vertebrae), and the figure is the area share on the diagonal of the confusion.
    p = osteomap.spine_phantom(spacing_mm=(1.0, 1.0, 2.0))
    r = osteomap.analyse_spine(p["image"], p["labels"], p["affine"], only=[22], stability=False,
                               reference=p["regions"], reference_values=([1], [2], [3]))
    ref = r["vertebrae"][0]["reference"]
    assert ref["agreement"] >= 0.90
    conf = np.array(ref["confusion_mm2"])
    assert conf.shape == (3, 3)
    assert ref["agreement"] == pytest.approx(np.trace(conf) / conf.sum())
    assert ref["compared_area_mm2"] == pytest.approx(conf.sum())
    plain = osteomap.analyse_spine(p["image"], p["labels"], p["affine"], only=[22], stability=False)
    assert plain["vertebrae"][0]["reference"] is None
    with pytest.raises(osteomap.InvalidInput):
        osteomap.analyse_spine(p["image"], p["labels"], p["affine"], only=[22], stability=False,
                               reference=p["regions"], reference_values=([1], [2]))


def test_spine_dataset_scores_across_subjects_and_reports_a_bad_case():
    cases = []
    for seed in (1, 2, 3, 4):
        p = osteomap.spine_phantom(seed=seed, spacing_mm=(1.0, 1.0, 2.0), osteoporotic=["L3"] if seed == 4 else None)
        cases.append({"subject": f"s{seed}", "image": p["image"], "labels": p["labels"], "affine": p["affine"]})
    bad = dict(cases[0], subject="bad", labels=cases[0]["image"].astype(np.int32))  # a CT given as the mask
    with pytest.warns(osteomap.OsteomapWarning, match="bad: failed"):
        r = osteomap.analyse_spine_dataset(cases + [bad], stability=False)
    assert r["failed_cases"] == 1
    status = {c["subject"]: c["status"] for c in r["cases"]}
    assert status == {"s1": "ok", "s2": "ok", "s3": "ok", "s4": "ok", "bad": "failed"}
    assert "label mask" in r["cases"][4]["reason"]
    across = {(c["subject"], v["name"]): v["outlier_dataset"]["outlier"] for c in r["cases"][:4] for v in c["vertebrae"]}
    assert across[("s4", "L3")]
    assert sum(across.values()) == 1


def rotation(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def test_register_rigid_recovers_a_known_motion(spine_case):
    _, labels, affine = spine_case
    s = osteomap.extract_surfaces(labels, affine, only=22)[22]
    truth = np.eye(4)
    truth[:3, :3] = rotation((1, 2, 3), 3.0)
    truth[:3, 3] = (1.2, -0.7, 0.9)
    moved = s["vertices"] @ truth[:3, :3].T + truth[:3, 3]
    r = osteomap.register_rigid(s["vertices"], s["faces"], moved, s["faces"])
    assert r["ok"] and r["status"] == "ok"
    recovered = r["transform"]
    err = s["vertices"] @ (recovered[:3, :3] - truth[:3, :3]).T + (recovered[:3, 3] - truth[:3, 3])
    assert np.abs(err).max() < 1e-3  # mm
    assert r["rmse_mm"] < 1e-3


def test_hausdorff_and_signed_distance_of_nested_cubes():
    outer = 2.0 * CUBE_V
    h = osteomap.hausdorff_distance(CUBE_V, CUBE_F, outer, CUBE_F)
    assert h["a_to_b"]["distance_mm"] == pytest.approx(1.0, abs=1e-12)  # inner corner → outer face
    assert h["b_to_a"]["distance_mm"] == pytest.approx(np.sqrt(3.0), abs=1e-12)  # outer corner → inner corner
    assert h["symmetric_mm"] == pytest.approx(np.sqrt(3.0), abs=1e-12)
    d = osteomap.surface_distance(CUBE_V, CUBE_F, outer, CUBE_F)
    assert d["sign_used"] == "inside_test"
    np.testing.assert_allclose(d["dist_followup_mm"], -1.0, atol=1e-6)  # inside the baseline: bone lost
    assert d["inside_vertices"] == 8


def test_analyse_followup_equals_osteomap_followup(exe, wrist_dir):
    ph = wrist_dir / "ph"
    f = {k: str(ph / f"{k}.nii.gz") for k in ("baseline_image", "baseline_labels", "followup_image",
                                                 "followup_labels")}
    out = wrist_dir / "followup"
    run(exe, "followup", "--baseline-image", f["baseline_image"], "--baseline-labels", f["baseline_labels"],
        "--followup-image", f["followup_image"], "--followup-labels", f["followup_labels"], "--only", "3,4",
        "--out", str(out), "--format", "ply")
    bi, ba, _ = osteomap.read_image(f["baseline_image"])
    bl, _, _ = osteomap.read_labels(f["baseline_labels"])
    fi, fa, _ = osteomap.read_image(f["followup_image"])
    fl, _, _ = osteomap.read_labels(f["followup_labels"])
    r = osteomap.analyse_followup(bi, bl, ba, fi, fl, fa, only=[3, 4])
    assert [b["label"] for b in r["bones"]] == [3, 4]
    # The same bones in both exams: none left out of the district alignment (as summary.json says).
    assert list(r["district_excluded"]) == []
    with open(out / "summary.json") as fh:
        assert json.load(fh)["district_excluded_labels"] == []
    # The triquetrum's (1350 mm^3) and the pisiform's (681 mm^3) follow-up labels swapped: both fail and say
    # why; no bone is left to lead the district, so none is left out of it.
    swapped = fl.copy()
    swapped[fl == 3] = 4
    swapped[fl == 4] = 3
    w = osteomap.analyse_followup(bi, bl, ba, fi, swapped, fa, only=[3, 4])
    assert list(w["district_excluded"]) == []
    assert [b["status"] for b in w["bones"]] == ["failed", "failed"]
    assert all("are the two labels the same bone?" in b["reason"] for b in w["bones"])
    with open(out / "bones.csv") as fh:
        rows = {int(row["label"]): row for row in csv.DictReader(fh)}
    for b in r["bones"]:
        assert b["status"] == "ok"
        cli = read_ply(str(out / "meshes" / f"label_{b['label']}.ply"))
        assert sorted(cli) == sorted(b["followup"])
        for key, array in cli.items():
            assert same(b["followup"][key], array), (b["label"], key)
        assert f"{b['hausdorff']['symmetric_mm']:.4f}" == rows[b["label"]]["hausdorff_mm"]


def test_followup_evidence_texture_option(wrist_dir):
    ph = wrist_dir / "ph"
    bi, ba, _ = osteomap.read_image(str(ph / "baseline_image.nii.gz"))
    bl, _, _ = osteomap.read_labels(str(ph / "baseline_labels.nii.gz"))
    fi, fa, _ = osteomap.read_image(str(ph / "followup_image.nii.gz"))
    fl, _, _ = osteomap.read_labels(str(ph / "followup_labels.nii.gz"))
    on = osteomap.analyse_followup(bi, bl, ba, fi, fl, fa, only=[3])["bones"][0]["followup"]
    off = osteomap.analyse_followup(bi, bl, ba, fi, fl, fa, only=[3],
                                    evidence_external_texture=False)["bones"][0]["followup"]
    assert "tex_external_z" in on and "tex_external_z" not in off
    # The option changes the evidence's texture term (and, through the candidate patches, the background the
    # noise is read on): the cues themselves are the same.
    for key in ("dist_followup_mm", "tex_change", "tex_diff"):
        assert same(on[key], off[key]), key


def test_followup_errors_name_the_exam():
    p = osteomap.wrist_phantom(spacing_mm=(1.0, 1.0, 2.0), erosions=0, healing=False)
    bl = p["baseline_labels"].copy()
    bl[bl == 5] = 0
    with pytest.raises(osteomap.InvalidInput) as e:
        osteomap.analyse_followup(p["baseline_image"], bl, p["affine"], p["followup_image"], p["followup_labels"],
                                  p["affine"], only=[5])
    assert e.value.input == "baseline_labels"
    assert str(e.value).startswith("baseline_labels: ")
