#!/usr/bin/env python3
"""The follow-up data-set step of workflow/Snakefile: every pair's bones.csv and sites.csv with a leading
`subject` column, and pairs.csv (subject, status ok or "failed: <error>", folder).

  combine_followup.py PAIRS_CSV BONES_CSV SITES_CSV subject=folder ...
"""
import csv
import json
import os
import sys


def main():
    out_pairs, out_bones, out_sites = sys.argv[1:4]
    pairs = [["subject", "status", "folder"]]
    tables = {"bones": [], "sites": []}
    for arg in sys.argv[4:]:
        pair, d = arg.split("=", 1)
        failed = os.path.join(d, "failed.json")
        if os.path.exists(failed):
            with open(failed) as f:
                pairs.append([pair, "failed: " + json.load(f)["reason"], d])
            continue
        pairs.append([pair, "ok", d])
        for name, rows in tables.items():
            with open(os.path.join(d, name + ".csv"), newline="") as f:
                t = list(csv.reader(f))
            if not rows:
                rows.append(["subject"] + t[0])
            rows.extend([pair] + r for r in t[1:])
    for path, rows in ((out_pairs, pairs), (out_bones, tables["bones"]), (out_sites, tables["sites"])):
        with open(path, "w", newline="") as f:
            csv.writer(f, lineterminator="\n").writerows(rows)


if __name__ == "__main__":
    main()
