#!/usr/bin/env python3
"""Runs one osteomap job of the workflow (workflow/Snakefile) and records a failing case.

  run_case.py --out DIR --log FILE [--ok 0,3] [--field key=value ...] -- osteomap ...

Exit codes of osteomap: those in --ok are success; 2 (an input refused) and 4 (a method did not converge)
are a recorded failure: DIR/failed.json (osteomap's own, from `spine --record-failure`, else one written here
with the --field values, the exit code and osteomap's error line), and this script exits 0 so that the other
subjects and the data-set step go on. Anything else (1: a bug, a signal, out of memory) is passed on: the job
fails and a rerun retries it.
"""
import argparse
import json
import os
import subprocess
import sys


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    p.add_argument("--log", required=True)
    p.add_argument("--ok", default="0")
    p.add_argument("--field", action="append", default=[])
    p.add_argument("cmd", nargs=argparse.REMAINDER)
    a = p.parse_args()
    cmd = a.cmd[1:] if a.cmd and a.cmd[0] == "--" else a.cmd
    os.makedirs(os.path.dirname(a.log) or ".", exist_ok=True)
    with open(a.log, "w") as f:
        f.write(" ".join(cmd) + "\n")
        f.flush()
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode
    if rc in {int(c) for c in a.ok.split(",")}:
        return 0
    if rc in (2, 4):
        marker = os.path.join(a.out, "failed.json")
        if not os.path.exists(marker):
            with open(a.log) as f:
                errors = [l.strip() for l in f if l.startswith("osteomap: error:")]
            record = dict(kv.split("=", 1) for kv in a.field)
            record.update(status="failed", exit_code=rc,
                          reason=errors[-1][len("osteomap: error: "):] if errors else f"exit code {rc}")
            os.makedirs(a.out, exist_ok=True)
            with open(marker, "w") as f:
                json.dump(record, f, indent=2)
                f.write("\n")
        print(f"{a.out}: failed (exit code {rc}), recorded in {marker}", file=sys.stderr)
        return 0
    print(f"{cmd[0] if cmd else '?'} exited with {rc} (see {a.log})", file=sys.stderr)
    return rc if rc > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
