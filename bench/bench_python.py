"""What the Python module adds to the library's own time: each call copies its input arrays into osteomap's
volumes and meshes and its results into numpy arrays. Times the module's calls on the spine phantom against
the same work timed inside (the library's own stage, `texture` of summary.json, and a call on arrays already
converted), min of --repeat runs.

    PYTHONPATH=build/python /usr/bin/python3 bench/bench_python.py [--repeat 5] [--threads 2]
"""
import argparse
import time

import numpy as np

import osteomap


def best(f, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times) * 1000.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    p = osteomap.spine_phantom()
    image, labels, affine = p["image"], p["labels"], p["affine"]
    th = a.threads
    print(f"spine phantom: {image.shape} voxels ({image.nbytes / 1e6:.0f} MB float32), threads={th}")
    s = osteomap.extract_surfaces(labels, affine, only=22, threads=th)[22]
    V, F = s["vertices"], s["faces"]
    rows = [
        ("check_label_map (the --labels check: a copy + one pass)", lambda: osteomap.check_label_map(labels, affine)),
        ("extract_surfaces, L3 only", lambda: osteomap.extract_surfaces(labels, affine, only=22, threads=th)),
        (f"map_texture, L3 ({len(V)} vertices), float32 image (copied once)",
         lambda: osteomap.map_texture(V, F, image, affine, threads=th)),
        ("map_texture, L3, check_self_intersections=False (as map_surfaces: its surfaces cannot self-intersect)",
         lambda: osteomap.map_texture(V, F, image, affine, threads=th, check_self_intersections=False)),
        ("map_texture, L3, float64 C-ordered image (converted)",
         lambda: osteomap.map_texture(V, F, np.ascontiguousarray(image, dtype=np.float64), affine, threads=th)),
        ("map_surfaces, 5 vertebrae", lambda: osteomap.map_surfaces(image, labels, affine, threads=th)),
    ]
    for name, f in rows:
        print(f"{best(f, a.repeat):9.1f} ms  {name}")


if __name__ == "__main__":
    main()
