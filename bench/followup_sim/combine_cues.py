#!/usr/bin/python3
"""Offline: how combinations of the follow-up's per-vertex cues would rank, on runs evaluate.py already made.

    /usr/bin/python3 bench/followup_sim/combine_cues.py --work /tmp/fsim/work --tag v5x [--oracle] [-v]

Reads every run `WORK/<case>/runs/<tag>/<contrast>` (meshes/<bone>.ply with the v: properties), the truth as
evaluate.py defines it (tol 0: a vertex of an eroded bone is eroded when it lies within a carved ball), and the
AUC pooled over each case's eroded bones. The cues: z_g = v:geom_z, z_t = v:tex_change_z, z_a = the robust z of
|v:tex_diff| over the bone (as followup.cpp's v:tex_external_z). Prints, per combination, the rows whose AUC
reaches the best single cue's (v:geom_norm, v:geom_z, v:tex_diff, |v:tex_diff|, v:tex_change) and the worst gap.

--oracle also picks, per row, the texture weight w that maximises the AUC given the truth: an upper bound of what
any rule choosing w from the data could reach in that family, not a method.
"""
import argparse
import glob
import json
import os
import sys

import numpy as np
from scipy.special import ndtr

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import plyio  # noqa: E402
from evaluate import auc, mesh_path  # noqa: E402


def cases(work, tag):
    for d in sorted(glob.glob(os.path.join(work, "*"))):
        name = os.path.basename(d)
        if "oedema" in name:
            continue
        if name.startswith("phantom"):
            w = json.load(open(os.path.join(d, "wrist_phantom.json")))
            sites = [s for s in w["sites"] if not s["healing"]]
            eroded = {s["bone"] for s in sites}
            bones = [dict(label=b["label"], name=b["name"], eroded=b["label"] in eroded) for b in w["bones"]]
            truth = dict(bones=bones, sites=sites)
        else:
            truth = json.load(open(os.path.join(d, "truth.json")))
        for out in sorted(glob.glob(os.path.join(d, "runs", tag, "*"))):
            if os.path.exists(os.path.join(out, "sites.csv")):
                yield name, os.path.basename(out), truth, out


def robust_z(x):
    x = np.asarray(x, float)
    f = np.isfinite(x)
    m = np.median(x[f])
    return (x - m) / max(1.4826 * np.median(np.abs(x[f] - m)), 1e-6)


def load(truth, out):
    parts = []
    for b in truth["bones"]:
        if not b["eroded"]:
            continue
        raw, _ = plyio.read_ply(mesh_path(out, b["label"], b["name"]))
        p = np.stack([raw["x"], raw["y"], raw["z"]], 1).astype(float)
        d = np.full(len(p), np.inf)
        for s in truth["sites"]:
            if s["bone"] == b["label"]:
                d = np.minimum(d, np.linalg.norm(p - np.array(s["ball_centre_mm"]), axis=1) - s["radius_mm"])
        raw["pos"] = d <= 0
        raw["za"] = robust_z(np.abs(raw["tex_diff"]))
        parts.append(raw)
    return {k: np.concatenate([r[k] for r in parts]) for k in parts[0]}


def pos(x):
    return np.maximum(0.0, np.where(np.isfinite(x), x, 0.0))


def gate(r):
    return ndtr(np.where(np.isfinite(r["geom_z"]), r["geom_z"], 0.0) - 1.0)


def texture(r):  # the evidence's texture term (followup.h step 4)
    return 0.5 * (pos(r["tex_change_z"]) + pos(r["za"]))


def ranks(x):
    from scipy.stats import rankdata
    return rankdata(np.where(np.isfinite(x), x, 0.0)) / len(x)


FIXED = {
    "evidence (as written)": lambda r: r["followup_evidence"],
    "z_g + gate*w*T, w=0.5": lambda r: pos(r["geom_z"]) + 0.5 * gate(r) * texture(r),
    "z_g + gate*w*T, w=2": lambda r: pos(r["geom_z"]) + 2.0 * gate(r) * texture(r),
    "z_g + T, ungated": lambda r: pos(r["geom_z"]) + texture(r),
    "max(z_g, T)": lambda r: np.maximum(pos(r["geom_z"]), texture(r)),
    "rank(z_g) + rank(T)": lambda r: ranks(r["geom_z"]) + ranks(texture(r)),
    "L2 norm (z_g, gate*T)": lambda r: np.sqrt(pos(r["geom_z"]) ** 2 + gate(r) * texture(r) ** 2),
    "L1.5 norm (z_g, gate*T)": lambda r: (pos(r["geom_z"]) ** 1.5 + gate(r) * texture(r) ** 1.5) ** (1 / 1.5),
}
WEIGHTS = [0, 0.125, 0.25, 0.5, 1, 2, 4, 8, 16, 32]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", required=True)
    ap.add_argument("--tag", required=True)
    ap.add_argument("--oracle", action="store_true")
    ap.add_argument("-v", action="store_true", help="one line per row")
    a = ap.parse_args(argv)
    met = {k: 0 for k in FIXED}
    worst = {k: 0.0 for k in FIXED}
    oracle_met = {"gated w*T": 0, "ungated w1*z_a + w2*z_t": 0}
    rows = 0
    for name, con, truth, out in cases(a.work, a.tag):
        r = load(truth, out)
        t = r["pos"]
        singles = [r["geom_norm"], r["geom_z"], r["tex_diff"], np.abs(r["tex_diff"]), r["tex_change"]]
        best = max(auc(s, t) for s in singles)
        rows += 1
        line = f"{name:24s} {con:5s} best {best:.5f}"
        for k, f in FIXED.items():
            d = auc(f(r), t) - best
            met[k] += d >= 0
            worst[k] = min(worst[k], d)
        if a.oracle:
            g = {w: auc(pos(r["geom_z"]) + w * gate(r) * texture(r), t) for w in WEIGHTS}
            u = {(w1, w2): auc(pos(r["geom_z"]) + w1 * pos(r["za"]) + w2 * pos(r["tex_change_z"]), t)
                 for w1 in WEIGHTS for w2 in WEIGHTS}
            bg, bu = max(g, key=g.get), max(u, key=u.get)
            oracle_met["gated w*T"] += g[bg] >= best
            oracle_met["ungated w1*z_a + w2*z_t"] += u[bu] >= best
            line += f"  oracle w {bg} {g[bg] - best:+.5f}  oracle (w1, w2) {bu} {u[bu] - best:+.5f}"
        if a.v:
            print(line, flush=True)
    print(f"{rows} rows; rows >= the best single cue, and the worst gap:")
    for k in FIXED:
        print(f"  {k:28s} {met[k]:3d}  {worst[k]:+.5f}")
    if a.oracle:
        for k, n in oracle_met.items():
            print(f"  oracle, {k:20s} {n:3d}")


if __name__ == "__main__":
    main()
