#!/usr/bin/python3
"""Oedema (texture-only) sites of evaluate.py runs as a markdown table: per row the erosion sites (found/carved,
false, false bones), the oedema sites (found/true, false sites, false bones, eroded bones flagged) and, for the
found ones, reported / true volume and median change / true change.

    /usr/bin/python3 bench/followup_sim/oedema_table.py A.json [B.json …]
"""
import json
import math
import os
import sys

import numpy as np


def truth_of(case_dir):
    for name in ("truth.json", "wrist_phantom.json"):
        p = os.path.join(case_dir, name)
        if os.path.exists(p):
            return name, json.load(open(p))
    return None, {}


def main(paths):
    print("| case | contrast | erosion sites (found, false, false bones) | oedema found | false oedema sites | "
          "false oedema bones | eroded bones flagged | volume found / true | median change found / true |")
    print("|---|---|---|---|---|---|---|---|---|")
    tot = dict(found=0, true=0, false=0, fbones=0, eroded=0)
    for path in paths:
        d = json.load(open(path))
        work = d["config"]["work"]
        sim_args = d["config"].get("sim_args", "")
        for r in d["results"]:
            o = r.get("oedema")
            if o is None:
                continue
            if r["subject"] == "phantom":
                po = d["config"].get("phantom_oedema", 0)
                cdir = os.path.join(work, f"phantom_s{r['seed']}" + (f"_oedema{po}" if po else ""))
            else:
                sa = sim_args.split()
                cdir = os.path.join(work, f"{r['subject']}_s{r['seed']}_{r['spacing']}" +
                                    ("_" + "_".join(a.lstrip("-") for a in sa) if sa else ""))
            kind, t = truth_of(cdir)
            true = t.get("oedema_sites", [])
            ratios_v, ratios_c = [], []
            for s in true:
                m = np.array(s.get("ball_centre_mm", s.get("centre_mm")))
                hit = [x for x in o["sites"] if x["label"] == s["bone"] and
                       np.linalg.norm(np.array(x["centre_mm"]) - m) <= s["radius_mm"] + 1.0]
                if not hit:
                    continue
                if kind == "wrist_phantom.json":
                    tv, tc = s["volume_mm3"], s["followup_intensity"] - s["baseline_intensity"]
                else:
                    c = t["contrasts"][r["contrast"]] if isinstance(t["contrasts"], dict) else None
                    tv = 4.0 / 3.0 * math.pi * s["radius_mm"] ** 3
                    tc = (c["oedema"] - c["marrow"]) if c else float("nan")
                ratios_v.append(hit[0]["volume_mm3"] / tv)
                ratios_c.append(hit[0].get("median_change", hit[0]["mean_change"]) / tc if tc else float("nan"))
            fmt = lambda v: "–" if not v else f"{min(v):.2f}–{max(v):.2f}"
            n_true = o["found"] + o["missed"]
            print(f"| {r['subject']} s{r['seed']} {r['spacing']} | {r['contrast']} | {r['found']}/{r['found'] + r['missed']}, "
                  f"{r['false_sites']}, {len(r['false_bones'])} | {o['found']}/{n_true} | {o['false_sites']} | "
                  f"{len(o['false_bones'])} | {len(o['eroded_bones_flagged'])} | {fmt(ratios_v)} | {fmt(ratios_c)} |")
            tot["found"] += o["found"]
            tot["true"] += n_true
            tot["false"] += o["false_sites"]
            tot["fbones"] += len(o["false_bones"])
            tot["eroded"] += len(o["eroded_bones_flagged"])
    print(f"\nOedema, all rows: {tot['found']}/{tot['true']} found, {tot['false']} false sites, {tot['fbones']} false "
          f"bones, {tot['eroded']} eroded bones flagged as oedema.")


if __name__ == "__main__":
    main(sys.argv[1:])
