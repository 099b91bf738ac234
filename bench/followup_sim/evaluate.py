#!/usr/bin/python3
"""Evaluation of `osteomap followup` on the independent simulator (simulate.py): per case, ROC AUC of every
per-vertex score over each eroded bone's follow-up vertices, and erosion sites found / missed / false.

    /usr/bin/python3 bench/followup_sim/evaluate.py --subjects control,injury --seeds 1,2 --contrasts t1,stir,ct \
        --runner cli --osteomap build/osteomap --work /tmp/followup_sim

Cases are simulated into --work (kept and reused when truth.json exists). Runners:
- `cli`: `osteomap followup … --format ply` with --extra arguments, as a user runs it;
- `driver`: bench/followup_sim/followup_sim_driver (built with the benches), which calls analyse_followup with
  options osteomap's command line does not have yet (--extra passes them, see the driver's --help).
Both write meshes/<bone>.ply (binary PLY, every v: property) and sites.csv, which this script reads.

Truth per follow-up vertex p of an eroded bone (world mm): eroded when |p − m| ≤ r + tol_in for a carved ball
(centre m, radius r) of that bone; unchanged when |p − m| > r + tol_out for all of them; vertices in between
(the cavity's rim, within the surfaces' placement error) are left out. AUC: pairwise (Mann–Whitney, ties ½) over
the eroded bones' vertices pooled per case; per bone in the CSV. A reported site matches a carved site of the
same bone when its centroid is within r + match_mm of m; unmatched reported sites are false sites; a clean bone
with any reported site is a false bone.

Oedema (texture-only) sites, when the case has them (simulate.py --oedema-sites K; the phantom with
--phantom-oedema K): a true oedema ball (centre m, radius r) is found when oedema_sites.csv has a site on its
bone whose centre lies within r + match_mm of m; unmatched reported oedema sites are false oedema sites; a bone
without a true oedema ball that has one is a false oedema bone (an eroded bone so flagged: an erosion read as
oedema). On the simulator's CT contrast oedema has the marrow's grey level (invisible by construction), so
found = 0 is the expected result there and any reported one is false.
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import plyio  # noqa: E402

WRIST_STEMS = {1: "scaphoid", 2: "lunate", 4: "pisiform", 7: "capitate", 13: "mc3"}
DEFAULT_SCORES = ["v:geom_norm", "v:tex_diff", "v:followup_eps_1", "v:followup_product"]


def auc(scores, truth):
    s = np.asarray(scores, float)
    t = np.asarray(truth, bool)
    ok = np.isfinite(s)
    s, t = s[ok], t[ok]
    npos, nneg = int(t.sum()), int((~t).sum())
    if npos == 0 or nneg == 0:
        return float("nan")
    order = np.argsort(s, kind="mergesort")
    ss = s[order]
    ranks = np.empty(len(s))
    # average ranks of ties
    i = 0
    uniq, first, counts = np.unique(ss, return_index=True, return_counts=True)
    avg = first + (counts + 1) / 2.0
    ranks[order] = np.repeat(avg, counts)
    return float((ranks[t].sum() - npos * (npos + 1) / 2.0) / (npos * nneg))


def _midranks(x):
    """Midranks (1-based, ties averaged) of x."""
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    _, first, counts = np.unique(xs, return_index=True, return_counts=True)
    r = np.empty(len(x))
    r[order] = np.repeat(first + (counts + 1) / 2.0, counts)
    return r


def delong_difference(score_a, score_b, truth):
    """AUC(a) − AUC(b) on the same vertices and its standard error by DeLong, DeLong & Clarke-Pearson (1988),
    "Comparing the areas under two or more correlated ROC curves", Biometrics 44: 837–845, with the midrank
    placements of Sun & Xu (2014). It treats the vertices as independent samples; neighbouring vertices of a
    mesh are not, so the error is a lower bound of the real one."""
    a, b = np.asarray(score_a, float), np.asarray(score_b, float)
    t = np.asarray(truth, bool)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b, t = a[ok], b[ok], t[ok]
    m, n = int(t.sum()), int((~t).sum())
    if m < 2 or n < 2:
        return float("nan"), float("nan")
    v10, v01 = [], []
    for s in (a, b):
        r_all, r_pos, r_neg = _midranks(s), _midranks(s[t]), _midranks(s[~t])
        v10.append((r_all[t] - r_pos) / n)        # placement of each positive among the negatives
        v01.append(1.0 - (r_all[~t] - r_neg) / m)  # of each negative among the positives
    aucs = [float(x.mean()) for x in v10]
    s10, s01 = np.cov(np.stack(v10)), np.cov(np.stack(v01))
    var = (s10[0, 0] + s10[1, 1] - 2 * s10[0, 1]) / m + (s01[0, 0] + s01[1, 1] - 2 * s01[0, 1]) / n
    return aucs[0] - aucs[1], float(np.sqrt(max(var, 0.0)))


def simulate_case(work, subject, seed, spacing, sim_args):
    """A simulated case: (case dir, spacing tag, truth, {contrast: (baseline image, follow-up image)}, labels)."""
    tag = "iso" if spacing == [0.4, 0.4, 0.4] else "x".join(f"{s:g}" for s in spacing)
    d = os.path.join(work, f"{subject}_s{seed}_{tag}" + ("_" + "_".join(a.lstrip("-") for a in sim_args)
                                                         if sim_args else ""))
    if not os.path.exists(os.path.join(d, "truth.json")):
        cmd = [sys.executable, os.path.join(HERE, "simulate.py"), "--subject", subject, "--seed", str(seed), "--out", d,
               "--spacing", *[str(s) for s in spacing], "--quiet"] + sim_args
        subprocess.run(cmd, check=True)
    truth = json.load(open(os.path.join(d, "truth.json")))
    images = {c: (os.path.join(d, c, "baseline_image.nii.gz"), os.path.join(d, c, "followup_image.nii.gz"))
              for c in truth["contrasts"]}
    labels = (os.path.join(d, "baseline_labels.nii.gz"), os.path.join(d, "followup_labels.nii.gz"))
    return d, tag, truth, images, labels


def phantom_case(work, osteomap, seed, oedema=0):
    """osteomap's own wrist phantom (T1-like, 0.4 × 0.4 × 0.8 mm), its truth in the simulator's form: erosion
    sites (not the healing one) with their ball centres and radii; bones without an erosion are clean."""
    d = os.path.join(work, f"phantom_s{seed}" + (f"_oedema{oedema}" if oedema else ""))
    if not os.path.exists(os.path.join(d, "wrist_phantom.json")):
        subprocess.run([osteomap, "--quiet", "phantom", "wrist", "--seed", str(seed), "--out", d] +
                       (["--oedema", str(oedema)] if oedema else []), check=True, stdout=subprocess.DEVNULL)
    w = json.load(open(os.path.join(d, "wrist_phantom.json")))
    sites = [dict(bone=s["bone"], ball_centre_mm=s["ball_centre_mm"], radius_mm=s["radius_mm"],
                  depth_mm=s["depth_mm"], kind="erosion") for s in w["sites"] if not s["healing"]]
    eroded = sorted({s["bone"] for s in sites})
    truth = dict(bones=[dict(label=b["label"], name=b["name"], eroded=b["label"] in eroded) for b in w["bones"]],
                 sites=sites, eroded_bones=eroded, clean_bones=[b["label"] for b in w["bones"] if b["label"] not in eroded],
                 oedema_sites=[dict(bone=s["bone"], ball_centre_mm=s["centre_mm"], radius_mm=s["radius_mm"], kind="oedema")
                               for s in w.get("oedema_sites", [])])
    images = {"t1": (os.path.join(d, "baseline_image.nii.gz"), os.path.join(d, "followup_image.nii.gz"))}
    labels = (os.path.join(d, "baseline_labels.nii.gz"), os.path.join(d, "followup_labels.nii.gz"))
    return d, "0.4x0.4x0.8", truth, images, labels


def run_followup(args, images, labels, out):
    if os.path.exists(os.path.join(out, "sites.csv")) and not args.rerun:
        return 0.0
    inputs = ["--baseline-image", images[0], "--baseline-labels", labels[0], "--followup-image", images[1],
              "--followup-labels", labels[1], "--out", out]
    if args.runner == "cli":
        cmd = [args.osteomap, "--quiet", "--threads", str(args.threads), "followup", *inputs, "--format", "ply",
               "--convention", "wrist"]
    else:
        cmd = [args.driver, "--threads", str(args.threads), *inputs]
    cmd += args.extra.split()
    t0 = time.time()
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}\nexit {r.returncode}: {r.stderr[-2000:]}")
    return time.time() - t0


def read_sites(out):
    sites = []
    with open(os.path.join(out, "sites.csv")) as f:
        for row in csv.DictReader(f):
            sites.append(dict(label=int(row["label"]), area=float(row["area_mm2"]),
                              centroid=np.array([float(row[f"centroid_{a}_mm"]) for a in "xyz"]),
                              max_depth=float(row["max_depth_mm"]), mean_score=float(row["mean_score"])))
    return sites


def read_oedema_sites(out):
    p = os.path.join(out, "oedema_sites.csv")
    if not os.path.exists(p):
        return None
    with open(p) as f:
        return [dict(label=int(row["label"]), volume=float(row["volume_mm3"]), area=float(row["area_mm2"]),
                     mean_change=float(row["mean_change"]), mean_z=float(row["mean_change_z"]),
                     centre=np.array([float(row[f"centre_{a}_mm"]) for a in "xyz"])) for row in csv.DictReader(f)]


def score_oedema(args, truth, out):
    """Oedema sites found / missed / false (module docstring); None when the run wrote no oedema_sites.csv."""
    reported = read_oedema_sites(out)
    if reported is None:
        return None
    true_sites = truth.get("oedema_sites", [])

    def match(r, s):
        return r["label"] == s["bone"] and np.linalg.norm(r["centre"] - np.array(s["ball_centre_mm"])) <= \
            s["radius_mm"] + args.match_mm
    found = sum(any(match(r, s) for r in reported) for s in true_sites)
    false_sites = sum(not any(match(r, s) for s in true_sites) for r in reported)
    oedema_bones = {s["bone"] for s in true_sites}
    false_bones = sorted({r["label"] for r in reported if r["label"] not in oedema_bones})
    eroded_flagged = sorted({r["label"] for r in reported if r["label"] in truth.get("eroded_bones", [])})
    return dict(found=found, missed=len(true_sites) - found, false_sites=false_sites, false_bones=false_bones,
                eroded_bones_flagged=eroded_flagged, reported=len(reported),
                sites=[dict(label=r["label"], volume_mm3=r["volume"], area_mm2=r["area"], mean_change=r["mean_change"],
                            mean_z=r["mean_z"], centre_mm=r["centre"].tolist()) for r in reported])


def mesh_path(out, label, name=""):
    for stem in (WRIST_STEMS.get(label, ""), name.lower(), f"label_{label}", str(label)):
        p = os.path.join(out, "meshes", stem + ".ply")
        if stem and os.path.exists(p):
            return p
    raise FileNotFoundError(f"{out}/meshes: no mesh for label {label}")


def evaluate_case(args, truth, out, score_names):
    per_bone = []
    pooled = {}
    pooled_truth = []
    sites_by_bone = {}
    for s in truth["sites"]:
        sites_by_bone.setdefault(s["bone"], []).append(s)
    for b in truth["bones"]:
        if not b["eroded"]:
            continue
        raw, _ = plyio.read_ply(mesh_path(out, b["label"], b["name"]))
        # The PLY writer drops the "v:" of property names; put it back so names match property_names.h.
        props = {(k if k in "xyz" else "v:" + k): v for k, v in raw.items()}
        P = np.stack([props["x"], props["y"], props["z"]], axis=1).astype(float)
        dmin = np.full(len(P), np.inf)
        for s in sites_by_bone[b["label"]]:
            dmin = np.minimum(dmin, np.linalg.norm(P - np.array(s["ball_centre_mm"]), axis=1) - s["radius_mm"])
        pos = dmin <= args.tol_in
        neg = dmin > args.tol_out
        keep = pos | neg
        row = dict(label=b["label"], name=b["name"], positives=int(pos.sum()), negatives=int(neg.sum()))
        names = score_names or sorted(k for k in props if k.startswith("v:"))
        for k in names:
            # abs(v:name): the magnitude of a signed score (e.g. abs(v:tex_diff), TextureChange::Absolute)
            inner = k[4:-1] if k.startswith("abs(") and k.endswith(")") else k
            if inner not in props:
                continue
            val = np.abs(props[inner]) if inner != k else props[k]
            row[k] = auc(val[keep], pos[keep])
            pooled.setdefault(k, []).append(val[keep])
        pooled_truth.append(pos[keep])
        per_bone.append(row)
    t = np.concatenate(pooled_truth)
    aucs = {k: auc(np.concatenate(v), t) for k, v in pooled.items() if len(v) == len(pooled_truth)}
    # The site score against each single cue on the same vertices: AUC difference and its DeLong error.
    delong = {}
    site = pooled.get(args.site_score_property)
    if site is not None and len(site) == len(pooled_truth):
        for k in args.single_cues.split(","):
            if k in pooled and len(pooled[k]) == len(pooled_truth):
                delong[k] = delong_difference(np.concatenate(site), np.concatenate(pooled[k]), t)
    # sites
    reported = read_sites(out)
    found, missed, false_sites = 0, 0, 0
    for s in truth["sites"]:
        m = np.array(s["ball_centre_mm"])
        hit = any(r["label"] == s["bone"] and np.linalg.norm(r["centroid"] - m) <= s["radius_mm"] + args.match_mm
                  for r in reported)
        found += hit
        missed += not hit
    for r in reported:
        ok = any(r["label"] == s["bone"] and np.linalg.norm(r["centroid"] - np.array(s["ball_centre_mm"]))
                 <= s["radius_mm"] + args.match_mm for s in truth["sites"])
        false_sites += not ok
    false_bones = sorted({r["label"] for r in reported if r["label"] in truth["clean_bones"]})
    return dict(auc=aucs, delong=delong, per_bone=per_bone, found=found, missed=missed, false_sites=false_sites,
                false_bones=false_bones, reported=len(reported), oedema=score_oedema(args, truth, out))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--subjects", default="control,injury")
    p.add_argument("--seeds", default="1,2")
    p.add_argument("--contrasts", default="t1,stir,ct")
    p.add_argument("--spacings", default="0.4,0.4,0.4", help="';'-separated voxel sizes, e.g. '0.4,0.4,0.4;0.4,0.4,0.8'")
    p.add_argument("--work", default="/tmp/osteomap_followup_sim")
    p.add_argument("--runner", choices=["cli", "driver"], default="cli")
    p.add_argument("--osteomap", default=os.path.join(HERE, "..", "..", "build", "osteomap"))
    p.add_argument("--driver", default=os.path.join(HERE, "..", "..", "build", "bench", "followup_sim_driver"))
    p.add_argument("--extra", default="", help="more arguments for the runner (one string)")
    p.add_argument("--tag", default="", help="name of this configuration (output folder); default from --extra")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--scores", default=",".join(DEFAULT_SCORES),
                   help="properties to score, abs(v:name) for a magnitude; 'all' = every v: one")
    p.add_argument("--single-cues", default="v:geom_norm,v:geom_z,v:tex_diff,v:tex_change",
                   help="the single cues the site score is compared with")
    p.add_argument("--site-score-property", default="v:followup_evidence")
    p.add_argument("--tol-in", type=float, default=0.0, help="eroded: within r + this of a ball centre, mm")
    p.add_argument("--tol-out", type=float, default=0.0, help="unchanged: farther than r + this, mm")
    p.add_argument("--match-mm", type=float, default=1.0)
    p.add_argument("--phantom-seeds", default="", help="also osteomap's wrist phantom at these seeds (T1 only)")
    p.add_argument("--phantom-oedema", type=int, default=0, help="oedema sites in the phantom cases (--oedema)")
    p.add_argument("--sim-args", default="", help="more arguments for simulate.py")
    p.add_argument("--rerun", action="store_true", help="run osteomap again even when its outputs exist")
    p.add_argument("--json", help="write every figure here")
    args = p.parse_args(argv)
    args.osteomap, args.driver = os.path.abspath(args.osteomap), os.path.abspath(args.driver)
    score_names = None if args.scores == "all" else args.scores.split(",")
    contrasts = args.contrasts.split(",")
    tag = args.tag or (args.runner + ("_" + "_".join(x.lstrip("-") for x in args.extra.split()) if args.extra else ""))
    results = []
    cases = []
    for spacing_s in [x for x in args.spacings.split(";") if x]:
        spacing = [float(x) for x in spacing_s.split(",")]
        for subject in [x for x in args.subjects.split(",") if x]:
            for seed in [int(x) for x in args.seeds.split(",") if x]:
                cases.append((subject, seed) + simulate_case(args.work, subject, seed, spacing, args.sim_args.split()))
    for seed in [int(x) for x in args.phantom_seeds.split(",") if x]:
        cases.append(("phantom", seed) + phantom_case(args.work, args.osteomap, seed, args.phantom_oedema))
    for subject, seed, case_dir, stag, truth, images, labels in cases:
        for c in contrasts:
            if c not in images:
                continue
            out = os.path.join(case_dir, "runs", tag, c)
            secs = run_followup(args, images[c], labels, out)
            r = evaluate_case(args, truth, out, score_names)
            r.update(subject=subject, seed=seed, spacing=stag, contrast=c, seconds=secs)
            results.append(r)
            a = r["auc"]
            singles = [a[k] for k in args.single_cues.split(",") if k in a]
            best = max(singles) if singles else float("nan")
            site_auc = a.get(args.site_score_property, float("nan"))
            r["best_single"] = best
            r["bar"] = bool(site_auc >= 0.95 and site_auc >= best and not r["false_bones"] and not r["missed"])
            # The same bar with the site score's shortfall against the best cue judged by its DeLong error:
            # "not worse" when the difference is > −1.96 standard errors (one-sided 2.5 %).
            best_cue = max((k for k in args.single_cues.split(",") if k in a), key=lambda k: a[k], default=None)
            diff, se = r["delong"].get(best_cue, (float("nan"), float("nan")))
            r["best_cue"], r["diff_best"], r["se_best"] = best_cue, diff, se
            r["bar_within_error"] = bool(site_auc >= 0.95 and diff > -1.96 * se and not r["false_bones"] and
                                         not r["missed"])
            print(f"{subject:8s} s{seed:<2d} {stag:11s} {c:5s} " +
                  " ".join(f"{k.replace('v:', '')}={a[k]:.4f}" for k in (score_names or sorted(a)) if k in a) +
                  f"  sites {r['found']}/{r['found'] + r['missed']} false {r['false_sites']}"
                  f" false_bones {r['false_bones']} best_single {best:.4f} bar {'met' if r['bar'] else 'NOT met'}"
                  f" diff {diff:+.5f} se {se:.5f} within_error {'met' if r['bar_within_error'] else 'NOT met'}" +
                  (f"  oedema {r['oedema']['found']}/{r['oedema']['found'] + r['oedema']['missed']}"
                   f" false {r['oedema']['false_sites']} false_bones {r['oedema']['false_bones']}"
                   f" eroded_flagged {r['oedema']['eroded_bones_flagged']}" if r.get("oedema") else ""),
                  flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(config=vars(args), results=results), f, indent=1, default=float)


if __name__ == "__main__":
    main()
