#!/usr/bin/python3
"""Markdown table of two evaluate.py runs side by side: a baseline (--before, the code before issue 14, whose
site score is the paper's product) and the current one (--after, the evidence as the site score), one row per
case (subject, seed, voxel size) × contrast, and a summary of the bar (issue 14: the site score's AUC ≥ 0.95 and
≥ the best single cue; every carved site found; no false bone).

    /usr/bin/python3 bench/followup_sim/table.py --before golden.json --after final.json
"""
import argparse
import json


def key(r):
    return (r["subject"] == "phantom", r["subject"], r["spacing"], r["seed"], ["t1", "stir", "ct"].index(r["contrast"]))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--before", required=True)
    p.add_argument("--after", required=True)
    p.add_argument("--site-score", default="v:followup_evidence")
    p.add_argument("--single-cues", default="v:geom_norm,v:geom_z,v:tex_diff,abs(v:tex_diff),v:tex_change")
    a = p.parse_args()
    before = {(r["subject"], r["seed"], r["spacing"], r["contrast"]): r for r in json.load(open(a.before))["results"]}
    after = sorted(json.load(open(a.after))["results"], key=key)
    cues = a.single_cues.split(",")

    def f(x):
        return "–" if x is None else f"{x:.4f}"

    def sites(r):
        return f"{r['found']}/{r['found'] + r['missed']}, {r['false_sites']}, {len(r['false_bones'])}"

    print("| case | contrast | geom_norm | tex_diff | \\|tex_diff\\| | tex_change | product | eps_1 | sites (product) | "
          "**evidence** | best single | evidence − best | sites (evidence) | bar |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    n_bar = n_auc = n_sites = n_095 = 0
    shortfalls = []
    for r in after:
        b = before.get((r["subject"], r["seed"], r["spacing"], r["contrast"]))
        A = r["auc"]
        ev = A.get(a.site_score)
        best = max(A[k] for k in cues if A.get(k) is not None)
        ok_auc = ev is not None and ev >= 0.95 and ev >= best
        ok_sites = not r["missed"] and not r["false_bones"]
        n_095 += ev is not None and ev >= 0.95
        n_auc += ok_auc
        n_sites += ok_sites
        n_bar += ok_auc and ok_sites
        if ev is not None and ev < best:
            shortfalls.append(best - ev)
        name = f"{r['subject']} s{r['seed']} {r['spacing']}"
        print(f"| {name} | {r['contrast']} | {f(A.get('v:geom_norm'))} | {f(A.get('v:tex_diff'))} | "
              f"{f(A.get('abs(v:tex_diff)'))} | {f(A.get('v:tex_change'))} | {f(A.get('v:followup_product'))} | "
              f"{f(A.get('v:followup_eps_1'))} | {sites(b) if b else '–'} | **{f(ev)}** | {f(best)} | "
              f"{ev - best:+.5f} | {sites(r)} | {'met' if ok_auc and ok_sites else 'not met'} |")
    print(f"\nRows: {len(after)}. Site score AUC ≥ 0.95 on {n_095}; ≥ the best single cue as well on {n_auc}"
          + (f" (short by {min(shortfalls):.5f}–{max(shortfalls):.5f} on the other {len(shortfalls)})" if shortfalls
             else "")
          + f"; every carved site found and no false bone on {n_sites}; the whole bar on {n_bar}.")
    tot = lambda rs, k: sum(r[k] for r in rs)
    bs = [before[k] for k in before]
    print(f"Sites, all rows: evidence {tot(after, 'found')}/{tot(after, 'found') + tot(after, 'missed')} found, "
          f"{tot(after, 'false_sites')} false sites, {sum(len(r['false_bones']) for r in after)} false bones; "
          f"before (product) {tot(bs, 'found')}/{tot(bs, 'found') + tot(bs, 'missed')} found, "
          f"{tot(bs, 'false_sites')} false sites, {sum(len(r['false_bones']) for r in bs)} false bones.")


if __name__ == "__main__":
    main()
