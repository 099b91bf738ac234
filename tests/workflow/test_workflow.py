#!/usr/bin/env python3
"""Tests of workflow/Snakefile and its Slurm profile (issue 13), run by ctest (tests/CMakeLists.txt, label
`workflow`). Exit 77 (ctest SKIP_RETURN_CODE) when snakemake is not installed.

  test_workflow.py setup        a cohort: 4 spine phantoms (seeds 1-4, seed 4 with an osteoporotic L3), one
                                subject whose CT is truncated, 2 wrist phantom pairs; their manifests
  test_workflow.py slurm        (a) dry run on the Slurm profile: the rules and the resources of every job;
                                then the sbatch command lines the profile makes (a fake sbatch records them)
  test_workflow.py local_run    (b) snakemake --cores 2; the data-set files equal `osteomap spine --manifest`
                                on the same cases byte for byte; the osteoporotic L3 is flagged across subjects;
                                the follow-up tables combine every pair's rows and are the bytes of
                                `osteomap followup --manifest` on the same pairs (each pair's folder too)
  test_workflow.py failed       (c) the broken subject is listed as failed with osteomap's error, the others
                                are complete; `osteomap report` on the workflow's OUT gathers the subjects'
                                meshes and names the failed one
  test_workflow.py rerun        (d) nothing to do after the run; after touching one subject's CT only that
                                subject and the data-set step run, and the data-set files stay the same

Options: --osteomap EXE --snakefile workflow/Snakefile --work DIR (a scratch folder shared by the tests).
"""
import argparse
import csv
import gzip
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import time

SKIP = 77
# Small cases: the whole file runs in well under a minute on 2 shared cores.
SPINE_ARGS = "--no-stability --criteria internal --format ply"
FOLLOWUP_ARGS = "--convention wrist --registration surface --only 1,2,7,8 --format ply"
SPINE_SUBJECTS = ["s1", "s2", "s3", "s4", "broken"]
DATASET_FILES = ["vertebrae.csv", "regions.csv", "subjects.csv"]


def fail(msg):
    print("FAILED: " + msg)
    sys.exit(1)


def check(cond, msg):
    if not cond:
        fail(msg)
    print("ok: " + msg)


def run(cmd, cwd, env=None, ok=(0,)):
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    if p.returncode not in ok:
        fail(f"{' '.join(cmd)} exited with {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return p


def snakemake(a, cwd, *extra, env=None, ok=(0,), config=()):
    cmd = ["snakemake", "-s", a.snakefile, "--config", "manifest=cases.csv", "followup_manifest=pairs.csv",
           "out=wf", "osteomap=" + a.osteomap, "spine_args=" + SPINE_ARGS, "followup_args=" + FOLLOWUP_ARGS,
           *config, *extra]
    e = dict(os.environ, CI="true", **(env or {}))  # CI=true: Snakemake polls cluster jobs every 1 s, not 10 s
    return run(cmd, cwd, env=e, ok=ok)


def voxels(path):
    with gzip.open(path, "rb") as f:
        dims = struct.unpack("<8h", f.read(352)[40:56])
    return dims[1] * dims[2] * dims[3]


def job_stats(text):
    """rule -> count from Snakemake's "Job stats" table."""
    stats, on = {}, False
    for line in text.splitlines():
        if line.startswith("job ") and "count" in line:
            on = True
            continue
        if on:
            m = re.match(r"^(\w+)\s+(\d+)", line)
            if m and m.group(1) != "total":
                stats[m.group(1)] = int(m.group(2))
            elif not line.strip():
                if stats:
                    break
    return stats


def cohort(a):
    return os.path.join(a.work, "cohort")


def setup(a):
    d = cohort(a)
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    for s in range(1, 5):
        extra = ["--osteoporotic", "L3"] if s == 4 else []
        run([a.osteomap, "--quiet", "phantom", "spine", "--out", f"ph{s}", "--seed", str(s), "--spacing",
             "2,2,2.5", *extra], d)
    os.makedirs(os.path.join(d, "bad"))
    with open(os.path.join(d, "ph1", "phantom_ct.nii.gz"), "rb") as f:
        data = f.read()
    with open(os.path.join(d, "bad", "ct.nii.gz"), "wb") as f:  # a truncated download
        f.write(data[: len(data) // 3])
    shutil.copy(os.path.join(d, "ph1", "phantom_seg-vert_msk.nii.gz"), os.path.join(d, "bad", "mask.nii.gz"))
    with open(os.path.join(d, "cases.csv"), "w") as f:
        f.write("subject,image,labels,centroids\n")
        for s in range(1, 5):
            f.write(f"s{s},ph{s}/phantom_ct.nii.gz,ph{s}/phantom_seg-vert_msk.nii.gz,ph{s}/phantom_seg-subreg_ctd.json\n")
        f.write("broken,bad/ct.nii.gz,bad/mask.nii.gz,\n")
    for s in (1, 2):
        run([a.osteomap, "--quiet", "phantom", "wrist", "--out", f"w{s}", "--seed", str(s), "--spacing", "1.2,1.2,1.8",
             "--erosions", "2"], d)
    with open(os.path.join(d, "pairs.csv"), "w") as f:
        f.write("subject,baseline_image,baseline_labels,followup_image,followup_labels\n")
        for s in (1, 2):
            f.write(f"w{s},w{s}/baseline_image.nii.gz,w{s}/baseline_labels.nii.gz,w{s}/followup_image.nii.gz,"
                    f"w{s}/followup_labels.nii.gz\n")
    print("ok: cohort in " + d)


def slurm(a):
    """(a) The Slurm profile: dry run, then the sbatch lines it submits (a fake sbatch that records and refuses)."""
    d = os.path.join(a.work, "slurm")
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    for n in ("cases.csv", "pairs.csv"):  # the same cases, from another working directory
        with open(os.path.join(cohort(a), n)) as f:
            text = re.sub(r",(?=ph|bad|w\d)", ",../cohort/", f.read())
        with open(os.path.join(d, n), "w") as f:
            f.write(text)
    profile = os.path.join(os.path.dirname(a.snakefile), "profiles", "slurm")
    out = snakemake(a, d, "--profile", profile, "--dry-run").stdout
    stats = job_stats(out)
    check(stats == {"all": 1, "followup_dataset": 1, "followup_pair": 2, "spine_case": 5, "spine_dataset": 1},
          f"dry run on the profile lists every job: {stats}")
    with_report = job_stats(snakemake(a, d, "--profile", profile, "--dry-run", config=["report=true"]).stdout)
    check(with_report == dict(stats, cohort_report=1), f"report=true adds the cohort page's job: {with_report}")
    # Memory of a spine job: 300 MB + 40 MB per million voxels of its CT (config.yaml), one per subject.
    for s in range(1, 5):
        mvox = voxels(os.path.join(cohort(a), f"ph{s}", "phantom_ct.nii.gz")) / 1e6
        mem = int(300 + 40 * mvox)
        block = re.search(r"rule spine_case:\n(?:    .*\n)*?    wildcards: subject=s%d\n    resources: ([^\n]*)" % s, out)
        check(block is not None and f"mem_mb={mem}," in block.group(1) and "runtime=" in block.group(1),
              f"s{s}: the dry run shows mem_mb={mem} ({mvox:.2f} Mvoxel) and a runtime: "
              f"{block.group(1) if block else out[-2000:]}")
    fake = os.path.join(d, "bin")
    os.makedirs(fake)
    with open(os.path.join(fake, "sbatch"), "w") as f:
        f.write('#!/bin/sh\necho "sbatch $*" >> "$SBATCH_LOG"\necho "no cluster here" >&2\nexit 1\n')
    os.chmod(os.path.join(fake, "sbatch"), 0o755)
    log = os.path.join(d, "sbatch.log")
    env = {"PATH": fake + os.pathsep + os.environ["PATH"], "SBATCH_LOG": log}
    snakemake(a, d, "--profile", profile, "--restart-times", "0", env=env, ok=(1,))
    with open(log) as f:
        lines = f.read().splitlines()
    check(len(lines) == 7, f"the 5 spine and 2 follow-up jobs are submitted first: {len(lines)} sbatch calls")
    spine = [l for l in lines if "--job-name=osteomap-spine_case-" in l]
    check(len(spine) == 5 and all("--cpus-per-task=1" in l and re.search(r"--mem=3\d\d ", l) and "--time=" in l
                                  and l.rstrip().endswith(".sh") for l in spine),
          "each spine job: sbatch --cpus-per-task=1 --mem=<its mem_mb> --time=<runtime> <job script>\n  " + spine[0])


def read(path):
    with open(path, "rb") as f:
        return f.read()


def summary_before_provenance(path):
    text = read(path).decode()
    return text[: text.index('"provenance"')]


def compare_dataset(wf, direct):
    plots = sorted(os.listdir(os.path.join(direct, "plots")))
    check(plots == sorted(os.listdir(os.path.join(wf, "plots"))) and "cohort_trabecular.svg" in plots
          and "cohort_th_internal.svg" in plots, f"the same data-set plots: {plots}")
    for n in DATASET_FILES + ["plots/" + p for p in plots]:
        check(read(os.path.join(wf, n)) == read(os.path.join(direct, n)), f"{n}: the bytes of spine --manifest")
    check(summary_before_provenance(os.path.join(wf, "summary.json")) ==
          summary_before_provenance(os.path.join(direct, "summary.json")),
          "summary.json up to its provenance: the bytes of spine --manifest")


def local_run(a):
    """(b) A local run, checked against the single-process run of the same manifest."""
    d = cohort(a)
    for n in ("wf", "direct", ".snakemake"):
        shutil.rmtree(os.path.join(d, n), ignore_errors=True)
    t0 = time.time()
    snakemake(a, d, "--cores", "2", "--scheduler", "greedy")
    print(f"workflow: {time.time() - t0:.1f} s")
    run([a.osteomap, "--quiet", "spine", "--manifest", "cases.csv", "--out", "direct", *SPINE_ARGS.split()], d, ok=(3,))
    compare_dataset(os.path.join(d, "wf"), os.path.join(d, "direct"))
    with open(os.path.join(d, "wf", "vertebrae.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    flagged = sorted((r["subject"], r["name"]) for r in rows if r["outlier_dataset"] == "1")
    check(("s4", "L3") in flagged, f"the osteoporotic L3 of s4 is an outlier across subjects: {flagged}")
    fu = os.path.join(d, "wf", "followup")
    for name in ("bones", "sites", "oedema_sites"):
        with open(os.path.join(fu, f"followup_{name}.csv"), newline="") as f:
            combined = list(csv.reader(f))
        expect = []
        for pair in ("w1", "w2"):
            with open(os.path.join(fu, pair, f"{name}.csv"), newline="") as f:
                t = list(csv.reader(f))
            if not expect:
                expect.append(["subject"] + t[0])
            expect.extend([pair] + r for r in t[1:])
        least = {"bones": 8, "sites": 1, "oedema_sites": 0}[name]  # 4 bones per pair; sites: what the runs found
        check(combined == expect and len(combined) > least, f"followup_{name}.csv: every pair's rows ({len(combined) - 1})")
    # One implementation: `osteomap followup --manifest` on the same pairs writes the same tables and folders.
    t0 = time.time()
    run([a.osteomap, "--quiet", "followup", "--manifest", "pairs.csv", "--out", "direct_followup",
         *FOLLOWUP_ARGS.split()], d)
    print(f"followup --manifest, 2 pairs: {time.time() - t0:.1f} s")
    direct = os.path.join(d, "direct_followup")
    for name in ("pairs", "bones", "sites", "oedema_sites"):
        n = f"followup_{name}.csv"
        check(read(os.path.join(fu, n)) == read(os.path.join(direct, n)), f"followup/{n}: the bytes of followup --manifest")
    def files_of(top):  # without Snakemake's .snakemake_timestamp
        return sorted(os.path.relpath(os.path.join(r, f), top) for r, _, fs in os.walk(top) for f in fs
                      if not f.startswith("."))
    for pair in ("w1", "w2"):
        files = files_of(os.path.join(fu, pair))
        same = files == files_of(os.path.join(direct, pair)) and all((summary_before_provenance if n == "summary.json" else read)(os.path.join(fu, pair, n)) ==
                   (summary_before_provenance if n == "summary.json" else read)(os.path.join(direct, pair, n))
                   for n in files)
        check(same and "bones.csv" in files, f"followup/{pair}: {len(files)} files, the bytes of followup --manifest")


def failed(a):
    """(c) The truncated CT: listed as failed with osteomap's error; the others are complete."""
    wf = os.path.join(cohort(a), "wf")
    with open(os.path.join(wf, "subjects.csv"), newline="") as f:
        subjects = {r["subject"]: r for r in csv.DictReader(f)}
    check(sorted(subjects) == sorted(SPINE_SUBJECTS), f"every subject listed: {sorted(subjects)}")
    b = subjects["broken"]
    check(b["status"].startswith("failed: bad/ct.nii.gz: ") and "truncated" in b["status"] and b["vertebrae"] == "0",
          "broken: " + b["status"])
    with open(os.path.join(wf, "broken", "failed.json")) as f:
        marker = json.load(f)
    check(marker["exit_code"] == 2 and marker["error"] == "IoError" and "failed: " + marker["reason"] == b["status"],
          "broken/failed.json holds the error (exit code 2, IoError)")
    for s in ("s1", "s2", "s3", "s4"):
        r = subjects[s]
        check(r["status"] == "ok" and r["vertebrae"] == "5" and r["ok"] == "5", f"{s}: ok, 5 vertebrae")
        check(os.path.exists(os.path.join(wf, s, "meshes", "L3.ply")), f"{s}: its meshes are in wf/{s}/meshes")
    with open(os.path.join(wf, "vertebrae.csv"), newline="") as f:
        check(not any(r["subject"] == "broken" for r in csv.DictReader(f)), "no vertebra row for the broken subject")
    # The cohort report of the workflow's OUT: every subject's meshes (its PLY files), the failed one named.
    p = run([a.osteomap, "--quiet", "report", wf], cohort(a))
    check("broken: failed: " in p.stderr, "osteomap report wf names the failed subject on stderr")
    with open(os.path.join(wf, "report.html")) as f:
        html = f.read()
    key = '<script type="application/json" id="osteomap-data">'
    data = json.loads(html[html.index(key) + len(key): html.index("</script>", html.index(key))])
    subjects = {s["subject"]: s for s in data["cohort"]["subjects"] if s["kind"] == "spine"}
    check(sorted(subjects) == sorted(SPINE_SUBJECTS) and subjects["broken"]["run"] == -1
          and subjects["broken"]["status"].startswith("failed: "), "the report lists every subject, broken failed")
    pairs = {s["subject"]: s for s in data["cohort"]["subjects"] if s["kind"] == "followup"}
    check(sorted(pairs) == ["w1", "w2"] and all(
        len(data["runs"][pairs[w]["run"]]["meshes"]) == len(os.listdir(os.path.join(wf, "followup", w, "meshes")))
        == 4 for w in pairs), "the report has the follow-up pairs too, each with its 4 meshes")
    for s in ("s1", "s2", "s3", "s4"):
        run_ = data["runs"][subjects[s]["run"]]
        plys = sorted(f[:-4] for f in os.listdir(os.path.join(wf, s, "meshes")) if f.endswith(".ply"))
        vertices = []
        for m in sorted(run_["meshes"], key=lambda m: m["name"]):
            with open(os.path.join(wf, s, m["name"] + ".ply"), "rb") as f:
                head = f.read(4096).split(b"end_header")[0].decode()
            vertices.append((m["vertices"], m["faces"]) == (int(re.search(r"element vertex (\d+)", head).group(1)),
                                                            int(re.search(r"element face (\d+)", head).group(1))))
        check(run_["name"] == s and sorted(m["name"] for m in run_["meshes"]) == ["meshes/" + n for n in plys]
              and len(plys) == 5 and all(vertices), f"{s}: its 5 meshes in the report, vertex and face counts of its PLY files")


def rerun(a):
    """(d) Rerun: nothing to do; after touching s2's CT, only s2 and the data-set step."""
    d = cohort(a)
    out = snakemake(a, d, "--dry-run").stdout
    check("Nothing to be done" in out, "a rerun of the finished workflow has nothing to do")
    ct = os.path.join(d, "ph2", "phantom_ct.nii.gz")
    newest = max(os.path.getmtime(os.path.join(r, f)) for r, _, fs in os.walk(os.path.join(d, "wf")) for f in fs)
    t = max(time.time(), newest + 1)
    os.utime(ct, (t, t))
    stats = job_stats(snakemake(a, d, "--dry-run").stdout)
    check(stats == {"all": 1, "spine_case": 1, "spine_dataset": 1}, f"after touching s2's CT: {stats}")
    before = {s: os.path.getmtime(os.path.join(d, "wf", "logs", f"spine_{s}.log")) for s in SPINE_SUBJECTS}
    snakemake(a, d, "--cores", "2", "--scheduler", "greedy")
    after = {s: os.path.getmtime(os.path.join(d, "wf", "logs", f"spine_{s}.log")) for s in SPINE_SUBJECTS}
    check([s for s in SPINE_SUBJECTS if after[s] != before[s]] == ["s2"], "the rerun ran s2 only")
    compare_dataset(os.path.join(d, "wf"), os.path.join(d, "direct"))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("test", choices=["setup", "slurm", "local_run", "failed", "rerun"])
    p.add_argument("--osteomap", required=True)
    p.add_argument("--snakefile", required=True)
    p.add_argument("--work", required=True)
    a = p.parse_args()
    if shutil.which("snakemake") is None:
        print("skipped: snakemake not installed (apt-get install snakemake)")
        sys.exit(SKIP)
    a.osteomap = os.path.abspath(a.osteomap)
    a.snakefile = os.path.abspath(a.snakefile)
    os.makedirs(a.work, exist_ok=True)
    t0 = time.time()
    {"setup": setup, "slurm": slurm, "local_run": local_run, "failed": failed, "rerun": rerun}[a.test](a)
    print(f"{a.test}: passed in {time.time() - t0:.1f} s")


if __name__ == "__main__":
    main()
