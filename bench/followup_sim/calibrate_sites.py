#!/usr/bin/python3
"""The measurement behind the evidence site rule's constant (followup.h: site_peak_factor): on every case of an
evaluate.py run, per bone, the 99th percentile q of v:followup_evidence over the bone's background (as
analyse_followup defines it: vertices farther than 3 mm from every candidate patch, a patch being vertices with
evidence >= 6 and v:geom_z >= 2 of area >= 1 mm2), the peak evidence of every candidate patch that lies wholly
farther than 3 mm from the carved balls (noise), and the peak evidence on each carved ball (erosion), as ratios
to q. A factor between the largest noise ratio and the smallest erosion ratio separates them.

`--cue geometry` measures the same for the loss alone (followup.h: site_geometry_factor): q = the 99th
percentile of v:geom_z over the same background, the peaks those of v:geom_z. Cases with oedema
(simulate.py --oedema-sites, the phantom's --oedema) are read as well: their candidate patches on the oedema
bones are noise to the erosion rule.

    /usr/bin/python3 bench/followup_sim/calibrate_sites.py --work /tmp/fsim --tag new [--cue geometry]
"""
import argparse
import glob
import json
import os
import sys

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import evaluate  # noqa: E402
import plyio  # noqa: E402


def components(faces, mask):
    """Edge-connected components of the vertices in mask: a root id per vertex."""
    parent = np.arange(len(mask))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    for a, b in e[mask[e[:, 0]] & mask[e[:, 1]]]:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
    return np.array([find(i) for i in range(len(mask))])


def vertex_areas(p, faces):
    a = 0.5 * np.linalg.norm(np.cross(p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]]), axis=1)
    out = np.zeros(len(p))
    for k in range(3):
        np.add.at(out, faces[:, k], a / 3)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", required=True)
    ap.add_argument("--tag", required=True, help="the run's folder under runs/")
    ap.add_argument("--osteomap", default=os.path.join(evaluate.HERE, "..", "..", "build", "osteomap"))
    ap.add_argument("--cue", choices=["evidence", "geometry"], default="evidence",
                    help="the score whose peaks are measured against its own noise tail")
    ap.add_argument("--joint", action="store_true", help="print both ratios of every noise patch and erosion")
    a = ap.parse_args()
    noise, erosion, joint = [], [], []
    dirs = sorted(glob.glob(os.path.join(a.work, "*", "runs", a.tag)))
    for rdir in dirs:
        d = os.path.dirname(os.path.dirname(rdir))
        if os.path.basename(d).startswith("phantom_s"):
            seed, _, oedema = os.path.basename(d)[len("phantom_s"):].partition("_oedema")
            truth = evaluate.phantom_case(a.work, a.osteomap, int(seed), int(oedema or 0))[2]
        else:
            truth = json.load(open(os.path.join(d, "truth.json")))
        for c in sorted(os.listdir(rdir)):
            out = os.path.join(rdir, c)
            for b in truth["bones"]:
                raw, faces = plyio.read_ply(evaluate.mesh_path(out, b["label"], b["name"]))
                p = np.stack([raw["x"], raw["y"], raw["z"]], axis=1).astype(float)
                e, zg = raw["followup_evidence"].astype(float), raw["geom_z"].astype(float)
                area = vertex_areas(p, faces)
                cand = (e >= 6) & (zg >= 2)
                roots = components(faces, cand)
                patch = np.zeros(len(p), bool)
                patches = []
                for r in np.unique(roots[cand]):
                    m = roots == r
                    if area[m].sum() >= 1:
                        patch |= m
                        patches.append(m)
                bg = cKDTree(p[patch]).query(p)[0] > 3 if patch.any() else np.ones(len(p), bool)
                if bg.sum() < len(p) / 4:
                    bg = np.ones(len(p), bool)
                score = e if a.cue == "evidence" else zg
                q = np.quantile(score[bg], 0.99)
                qe, qg = np.quantile(e[bg], 0.99), np.quantile(zg[bg], 0.99)
                dball = np.full(len(p), np.inf)
                sites = [s for s in truth["sites"] if s["bone"] == b["label"]]
                for s in sites:
                    dball = np.minimum(dball, np.linalg.norm(p - np.array(s["ball_centre_mm"]), axis=1) - s["radius_mm"])
                for m in patches:
                    if (dball[m] > 3).all():
                        noise.append((score[m].max() / q, f"{os.path.basename(d)} {c} {b['name']}"))
                        joint.append(("noise", e[m].max() / qe, zg[m].max() / qg, noise[-1][1]))
                for s in sites:
                    inside = np.linalg.norm(p - np.array(s["ball_centre_mm"]), axis=1) <= s["radius_mm"]
                    erosion.append((score[inside].max() / q if inside.any() else 0.0, f"{os.path.basename(d)} {c} {b['name']}"))
                    if inside.any():
                        joint.append(("erosion", e[inside].max() / qe, zg[inside].max() / qg, erosion[-1][1]))
    noise.sort()
    erosion.sort()
    if a.joint:
        for kind, re, rg, where in sorted(joint, key=lambda j: (j[0], -j[1])):
            if kind == "erosion" and rg > 6 and re > 12:
                continue
            print(f"{kind:8s} evidence/q {re:6.2f} geometry/q {rg:6.2f}  {where}")
    print(f"{len(dirs)} cases; {len(noise)} noise patches, {len(erosion)} carved sites")
    if noise:
        print(f"largest noise peak / q99: {noise[-1][0]:.2f} ({noise[-1][1]}); next {[round(x, 2) for x, _ in noise[-4:-1]]}")
    if erosion:
        print(f"smallest erosion peak / q99: {erosion[0][0]:.2f} ({erosion[0][1]}); next {[round(x, 2) for x, _ in erosion[1:4]]}")
    if noise and erosion:
        print(f"geometric mean: {np.sqrt(noise[-1][0] * erosion[0][0]):.2f}")


if __name__ == "__main__":
    main()
