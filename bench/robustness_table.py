#!/usr/bin/env python3
"""Markdown table of an `osteomap robustness` summary.csv (bench/README "Robustness benchmark").

usage: bench/robustness_table.py [--foreign] DIR [DIR ...]   (each DIR an output folder of osteomap robustness)
One row per dataset, model and level: Dice, |ΔHU| p95 and the signed bias of the bone mean per criterion (every criterion of the runs;
E / I / X = euclidean / internal / external, Id / Xd = internal_deep / external_deep),
and on vertebrae median |ΔT1|, |ΔT2|, the number of slips, region agreement and the trabecular bias.
With --foreign: the foreign-mesh runs (models mesh_*) per inside test: bones refused, bones flagged (new
warnings), |ΔHU| p95 and bias per criterion, over the bones mapped.
"""
import csv
import json
import sys


def fmt(x, nd=0):
    try:
        v = float(x)
    except ValueError:
        return x
    if v != v:
        return "–"
    return f"{v:.{nd}f}"


def foreign(dirs):
    short = {"euclidean": "E", "internal": "I", "external": "X", "internal_deep": "Id", "external_deep": "Xd"}
    order = []
    for d in dirs:
        for r in csv.DictReader(open(f"{d}/summary.csv")):
            if r["model"].startswith("mesh_") and r["criterion"] not in order:
                order.append(r["criterion"])
    names = " / ".join(short.get(c, c) for c in order)
    print(f"| dataset | defect | level | inside | refused | flagged | \\|ΔHU\\| p95 {names} | bias {names} |")
    print("|---|---|---|---|---|---|---|---|")
    for d in dirs:
        dataset = json.load(open(f"{d}/summary.json"))["dataset"]
        by = {}
        keys = []
        for r in csv.DictReader(open(f"{d}/summary.csv")):
            if not r["model"].startswith("mesh_"):
                continue
            k = (r["model"], r["level"], r["inside"])
            if k not in by:
                keys.append(k)
                by[k] = {}
            by[k][r["criterion"]] = r
        for k in keys:
            per = [by[k].get(n) for n in order]
            any_row = next(r for r in per if r)
            dhu = " / ".join(fmt(r["dhu_p95"]) if r else "–" for r in per)
            bias = " / ".join(fmt(r["bias_mean"]) if r else "–" for r in per)
            level = "–" if k[0] in ("mesh_raw_mc", "mesh_inverted", "mesh_stl") else fmt(k[1], 3)
            print(f"| {dataset} | {k[0]} | {level} | {k[2]} | {fmt(any_row['refused_count'])} | "
                  f"{fmt(any_row['flagged_count'])} | {dhu} | {bias} |")


def main(dirs):
    short = {"euclidean": "E", "internal": "I", "external": "X", "internal_deep": "Id", "external_deep": "Xd"}
    order = []
    for d in dirs:
        for r in csv.DictReader(open(f"{d}/summary.csv")):
            if r["criterion"] not in order:
                order.append(r["criterion"])
    names = " / ".join(short.get(c, c) for c in order)
    print(f"| dataset | noise | level | Dice | \\|ΔHU\\| p95 {names} | bias {names} | \\|ΔT1\\| / \\|ΔT2\\| mm | slips | region agr. | trab. bias |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for d in dirs:
        dataset = json.load(open(f"{d}/summary.json"))["dataset"]
        rows = list(csv.DictReader(open(f"{d}/summary.csv")))
        keys = []
        by = {}
        for r in rows:
            k = (r["model"], r["level"], r["inside"])
            if k not in by:
                keys.append(k)
                by[k] = {}
            by[k][r["criterion"]] = r
        for k in keys:
            c = by[k]
            per = [c.get(n) for n in order]
            any_row = next(r for r in per if r)
            spine = "abs_t1_delta_mm" in any_row
            dhu = " / ".join(fmt(r["dhu_p95"]) if r else "–" for r in per)
            bias = " / ".join(fmt(r["bias_mean"]) if r else "–" for r in per)
            t = f"{fmt(any_row['abs_t1_delta_mm'], 1)} / {fmt(any_row['abs_t2_delta_mm'], 1)}" if spine else "–"
            slips = fmt(any_row["slip_count"]) if spine else "–"
            agr = fmt(any_row["region_agreement"], 3) if spine else "–"
            trab = fmt(any_row["trabecular_bias"], 1) if spine else "–"
            lost = float(any_row["lost_count"])
            level = fmt(k[1], 2) + (f" ({int(lost)} lost)" if lost > 0 else "")
            print(f"| {dataset} | {k[0]} | {level} | {fmt(any_row['dice'], 3)} | {dhu} | {bias} | {t} | {slips} | {agr} | {trab} |")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--foreign"]:
        foreign(sys.argv[2:])
    else:
        main(sys.argv[1:])
