#!/usr/bin/python3
"""Markdown table of two evaluate.py runs side by side: a baseline (--before, e.g. the code before issue 14 with the
paper's product as the site score) and the current one (--after, the evidence as the site score).

    /usr/bin/python3 bench/followup_sim/table.py --before golden.json --after new.json
"""
import argparse
import json


def key(r):
    return (r["subject"] == "phantom", r["subject"], r["spacing"], r["seed"], ["t1", "stir", "ct"].index(r["contrast"]))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--before", required=True)
    p.add_argument("--after", required=True)
    a = p.parse_args()
    before = {(r["subject"], r["seed"], r["spacing"], r["contrast"]): r for r in json.load(open(a.before))["results"]}
    after = sorted(json.load(open(a.after))["results"], key=key)

    def f(x):
        return "–" if x is None else f"{x:.4f}"

    def sites(r):
        return f"{r['found']}/{r['found'] + r['missed']}, {r['false_sites']}, {len(r['false_bones'])}"

    print("| case | contrast | geom_norm | tex_diff | product | eps_1 | sites (product) | geom_z | tex_change | "
          "**evidence** | best single | sites (evidence) | bar |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    n_bar = n_auc = n_sites = 0
    for r in after:
        b = before.get((r["subject"], r["seed"], r["spacing"], r["contrast"]))
        A = r["auc"]
        ev = A.get("v:followup_evidence")
        best = r["best_single"]
        ok_auc = ev is not None and ev >= 0.95 and ev >= best
        ok_sites = not r["missed"] and not r["false_bones"]
        n_auc += ok_auc
        n_sites += ok_sites
        n_bar += ok_auc and ok_sites
        name = f"{r['subject']} s{r['seed']} {r['spacing']}"
        margin = "" if ok_auc else f" ({ev - best:+.4f})"
        print(f"| {name} | {r['contrast']} | {f(b['auc'].get('v:geom_norm')) if b else '–'} | "
              f"{f(b['auc'].get('v:tex_diff')) if b else '–'} | {f(b['auc'].get('v:followup_product')) if b else '–'} | "
              f"{f(b['auc'].get('v:followup_eps_1')) if b else '–'} | {sites(b) if b else '–'} | "
              f"{f(A.get('v:geom_z'))} | {f(A.get('v:tex_change'))} | **{f(ev)}** | {f(best)} | {sites(r)} | "
              f"{'met' if ok_auc and ok_sites else 'not met' + margin} |")
    print(f"\nRows: {len(after)}; AUC bar (≥ 0.95 and ≥ best single) met on {n_auc}; sites bar (all found, no false "
          f"bone) on {n_sites}; both on {n_bar}.")


if __name__ == "__main__":
    main()
