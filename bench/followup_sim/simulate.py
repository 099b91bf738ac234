#!/usr/bin/python3
"""Independent follow-up simulator for evaluating `osteomap followup` (not a test fixture, not a product part).

Written without reading osteomap's wrist phantom: real carpal surfaces (ManskeLab sample meshes, closed carpals
and MC3 of two subjects) are voxelised, moved bone by bone, eroded by spherical cavities filled with pannus and
rendered in three contrasts. See README.md in this folder for the model and its numbers.

    /usr/bin/python3 bench/followup_sim/simulate.py --subject control --seed 1 --out /tmp/sim/control_s1

writes, under --out:
    baseline_labels.nii.gz, followup_labels.nii.gz          (uint8 bone labels, wrist convention numbering)
    <contrast>/baseline_image.nii.gz, <contrast>/followup_image.nii.gz   (float32 in [0, 1]) for t1, stir, ct
    truth.json                                              (bones, motions, sites, clean bones, grid, models)
World millimetres in the meshes' own scanner frame (RAS+ axis-aligned grid).
"""
import argparse
import json
import math
import os
import sys
import time

import nibabel as nib
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import plyio  # noqa: E402

MESH_DIR_DEFAULT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "shared", "data",
                                "manskelab_carpal_meshes")
# Labels in the wrist convention of osteomap (core/labels.h) so that `--convention wrist` names them.
LABELS = {"Scaphoid": 1, "Lunate": 2, "Pisiform": 4, "Capitate": 7, "MC3": 13}
SUBJECTS = {
    "control": ("ControlSample1", ["Scaphoid", "Lunate", "Pisiform", "Capitate"]),
    "injury": ("InjurySample1", ["Scaphoid", "Lunate", "Capitate", "MC3"]),
}
FINE_MM = 0.1  # partial volume: tissue classes decided on a 0.1 mm sub-grid, averaged per voxel

# Noise-free grey levels per tissue, in [0, 1]. 'field' amplitudes are the std of a smooth random texture.
CONTRASTS = {
    # T1-weighted: dark cortex, bright fatty marrow, intermediate soft tissue, pannus a little darker than it.
    "t1": dict(cortex=0.06, marrow=0.82, soft=0.38, pannus=0.28, oedema=0.45, marrow_field=0.04, soft_field=0.03,
               noise=0.03, noise_model="rician"),
    # Fat-suppressed T2 / STIR-like: marrow dark (fat suppressed), pannus and oedema bright.
    "stir": dict(cortex=0.04, marrow=0.14, soft=0.26, pannus=0.72, oedema=0.58, marrow_field=0.02, soft_field=0.03,
                 noise=0.03, noise_model="rician"),
    # CT-like (a window of about -200..1800 HU mapped to [0, 1]): bright cortex, trabecular bone, soft tissue;
    # pannus is soft tissue to CT, oedema invisible.
    "ct": dict(cortex=0.85, marrow=0.34, soft=0.13, pannus=0.15, oedema=0.34, marrow_field=0.05, soft_field=0.01,
               noise=0.02, noise_model="gaussian"),
}


# --------------------------------------------------------------------------------------------------------------
# geometry

def rotation_matrix(axis, angle_rad):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1 - math.cos(angle_rad)) * (k @ k)


def random_unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def vertex_normals(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    fn = np.cross(b - a, c - a)  # length = 2 × area: area weighting
    n = np.zeros_like(V)
    for k in range(3):
        np.add.at(n, F[:, k], fn)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def mesh_volume(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def voxelise_parity(V, F, origin, h, shape):
    """Inside flags at the sample points origin + (I, J, K)·h of a closed triangle mesh, by the parity of the
    crossings of the +z ray of each (I, J) column. Columns are offset by an irrational 1e-6 mm so that no column
    passes exactly through an edge or vertex. Returns (inside bool array, number of columns with odd crossings)."""
    nx, ny, nz = shape
    ox, oy, oz = origin
    ex, ey = 1e-6 * math.pi, 1e-6 * math.e
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    xmin = np.minimum(np.minimum(a[:, 0], b[:, 0]), c[:, 0])
    xmax = np.maximum(np.maximum(a[:, 0], b[:, 0]), c[:, 0])
    ymin = np.minimum(np.minimum(a[:, 1], b[:, 1]), c[:, 1])
    ymax = np.maximum(np.maximum(a[:, 1], b[:, 1]), c[:, 1])
    i0 = np.maximum(np.ceil((xmin - ox - ex) / h).astype(np.int64), 0)
    i1 = np.minimum(np.floor((xmax - ox - ex) / h).astype(np.int64), nx - 1)
    j0 = np.maximum(np.ceil((ymin - oy - ey) / h).astype(np.int64), 0)
    j1 = np.minimum(np.floor((ymax - oy - ey) / h).astype(np.int64), ny - 1)
    ni, nj = np.maximum(i1 - i0 + 1, 0), np.maximum(j1 - j0 + 1, 0)
    cnt = ni * nj
    tri = np.repeat(np.arange(len(F)), cnt)
    start = np.repeat(np.cumsum(cnt) - cnt, cnt)
    local = np.arange(cnt.sum()) - start
    ii = i0[tri] + local // nj[tri]
    jj = j0[tri] + local % nj[tri]
    qx, qy = ox + ii * h + ex, oy + jj * h + ey
    ax, ay, bx, by, cx, cy = a[tri, 0], a[tri, 1], b[tri, 0], b[tri, 1], c[tri, 0], c[tri, 1]
    wa = (bx - qx) * (cy - qy) - (by - qy) * (cx - qx)  # ∝ barycentric weight of a
    wb = (cx - qx) * (ay - qy) - (cy - qy) * (ax - qx)
    wc = (ax - qx) * (by - qy) - (ay - qy) * (bx - qx)
    area = wa + wb + wc
    hit = ((wa > 0) & (wb > 0) & (wc > 0)) | ((wa < 0) & (wb < 0) & (wc < 0))
    hit &= area != 0
    z = (wa * a[tri, 2] + wb * b[tri, 2] + wc * c[tri, 2])[hit] / area[hit]
    col = (ii * ny + jj)[hit]
    kk = np.clip(np.floor((z - oz) / h).astype(np.int64) + 1, 0, nz)
    counts = np.bincount(col * (nz + 1) + kk, minlength=nx * ny * (nz + 1)).reshape(nx * ny, nz + 1)
    odd = int(np.count_nonzero(counts.sum(axis=1) % 2))
    inside = (np.cumsum(counts[:, :nz], axis=1) % 2 == 1).reshape(nx, ny, nz)
    return inside, odd


def random_field(rng, n_waves, wavelength_mm):
    """A smooth random texture: sqrt(2/M) Σ cos(k_m·x + φ_m), |k_m| = 2π/λ with λ drawn in wavelength_mm, unit
    variance. Returns f(points (N, 3) mm) -> (N,)."""
    lam = rng.uniform(wavelength_mm[0], wavelength_mm[1], size=n_waves)
    k = np.stack([random_unit(rng) for _ in range(n_waves)]) * (2 * math.pi / lam)[:, None]
    phi = rng.uniform(0, 2 * math.pi, size=n_waves)
    scale = math.sqrt(2.0 / n_waves)

    def f(p):
        out = np.zeros(len(p))
        for m in range(n_waves):
            out += np.cos(p @ k[m] + phi[m])
        return scale * out

    return f


# --------------------------------------------------------------------------------------------------------------
# the model

class Bone:
    def __init__(self, name, label, path):
        self.name, self.label, self.path = name, label, path
        self.V, self.F = plyio.read_mesh(path)
        if mesh_volume(self.V, self.F) < 0:
            self.F = self.F[:, ::-1].copy()
        self.volume = mesh_volume(self.V, self.F)
        self.centroid = self.V.mean(axis=0)
        self.R, self.t = np.eye(3), np.zeros(3)
        self.angle_deg = 0.0

    def moved(self):
        return (self.V - self.centroid) @ self.R.T + self.centroid + self.t

    def to_baseline(self, p):
        """Follow-up world → baseline world (inverse motion)."""
        return (p - self.centroid - self.t) @ self.R + self.centroid

    def matrix(self):
        m = np.eye(4)
        m[:3, :3] = self.R
        m[:3, 3] = self.centroid + self.t - self.R @ self.centroid
        return m


def min_gap(Va, tree_b):
    d, _ = tree_b.query(Va, k=1, distance_upper_bound=5.0)
    return float(d.min())


def draw_motions(bones, rng, rot_deg, trans_mm, min_gap_mm, log):
    """Per-bone rigid motions about the bone's centroid: angle U(rot_deg) about a random axis, translation
    U(trans_mm) in a random direction. Pairs that come closer than min(baseline gap, min_gap_mm) have one of
    their two motions redrawn (the ranges are never shrunk)."""
    base_gap = {}
    trees = {b.label: cKDTree(b.V) for b in bones}
    for i, a in enumerate(bones):
        for b in bones[i + 1:]:
            base_gap[(a.label, b.label)] = min_gap(a.V, trees[b.label])

    def draw(b):
        b.angle_deg = rng.uniform(*rot_deg)
        b.R = rotation_matrix(random_unit(rng), math.radians(b.angle_deg))
        b.t = random_unit(rng) * rng.uniform(*trans_mm)

    for b in bones:
        draw(b)
    for attempt in range(2000):
        moved = {b.label: b.moved() for b in bones}
        mtrees = {l: cKDTree(v) for l, v in moved.items()}
        bad = []
        for i, a in enumerate(bones):
            for b in bones[i + 1:]:
                g0 = base_gap[(a.label, b.label)]
                if g0 > 5.0:
                    continue
                g1 = min_gap(moved[a.label], mtrees[b.label])
                if g1 < min(g0, min_gap_mm):
                    bad.append((a, b))
        if not bad:
            log(f"motions accepted after {attempt} redraws")
            return base_gap
        for a, b in bad:
            draw(a if rng.random() < 0.5 else b)
    raise RuntimeError("could not draw non-colliding motions")


class FineBox:
    """A block of the 0.1 mm sub-grid aligned to whole voxels: voxels [c0, c1) of the image grid."""

    def __init__(self, grid, c0, c1):
        self.c0, self.c1 = np.asarray(c0), np.asarray(c1)
        self.ns = grid["ns"]
        self.shape = tuple((self.c1 - self.c0) * self.ns)
        # World position of fine sample (I, J, K) of voxel block c0: voxel centre + ((I + ½)/ns − ½)·s.
        s = grid["spacing"]
        self.origin = grid["origin"] + self.c0 * s + (0.5 / self.ns - 0.5) * s

    def points(self, mask):
        idx = np.argwhere(mask)
        return self.origin + idx * FINE_MM

    def reduce(self, a):
        """Sum over the sub-samples of every voxel: (nx, ny, nz) of the coarse block."""
        n = self.c1 - self.c0
        return a.reshape(n[0], self.ns[0], n[1], self.ns[1], n[2], self.ns[2]).sum(axis=(1, 3, 5))


def fine_box(grid, V, pad_mm=1.2):
    s, o = grid["spacing"], grid["origin"]
    c0 = np.floor((V.min(axis=0) - pad_mm - o) / s).astype(int)
    c1 = np.ceil((V.max(axis=0) + pad_mm - o) / s).astype(int) + 1
    c0 = np.maximum(c0, 0)
    c1 = np.minimum(c1, grid["dims"])
    return FineBox(grid, c0, c1)


def bone_geometry(grid, V, F, log, what):
    box = fine_box(grid, V)
    inside, odd = voxelise_parity(V, F, box.origin, FINE_MM, box.shape)
    if odd:
        raise RuntimeError(f"{what}: {odd} columns cross the surface an odd number of times (not closed)")
    depth = ndimage.distance_transform_edt(inside, sampling=FINE_MM).astype(np.float32)
    depth[inside] -= 0.5 * FINE_MM  # the surface lies between the last inside and the first outside sample
    log(f"{what}: box {box.shape}, inside volume {inside.sum() * FINE_MM ** 3:.0f} mm3")
    return box, inside, depth


def choose_sites(bones, eroded, rng, radius_mm, depth_frac, sites_per_bone, fu_geo, log):
    """Erosion sites on the follow-up (moved) surfaces: a vertex c with outward normal n, a radius r and a depth d,
    ball centre m = c + (r − d)·n. Kept when the ball stays 1 mm clear of every other bone, the bone holds 20–80 %
    of the ball and balls on one bone are ≥ 1 mm apart."""
    moved = {b.label: b.moved() for b in bones}
    trees = {l: cKDTree(v) for l, v in moved.items()}
    sites = []
    for b in bones:
        if b.label not in eroded:
            continue
        V = moved[b.label]
        N = vertex_normals(V, b.F)
        box, inside, _ = fu_geo[b.label]
        mine = []
        for attempt in range(5000):
            if len(mine) == sites_per_bone:
                break
            vi = int(rng.integers(len(V)))
            r = rng.uniform(*radius_mm)
            d = rng.uniform(*depth_frac) * r
            m = V[vi] + (r - d) * N[vi]
            if any(np.linalg.norm(m - s["ball_centre_mm"]) < r + s["radius_mm"] + 1.0 for s in mine):
                continue
            if any(trees[o.label].query(m)[0] < r + 1.0 for o in bones if o.label != b.label):
                continue
            lo = np.maximum(np.floor((m - r - box.origin) / FINE_MM).astype(int), 0)
            hi = np.minimum(np.ceil((m + r - box.origin) / FINE_MM).astype(int) + 1, box.shape)
            sub = inside[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
            pts = box.origin + (np.argwhere(np.ones(sub.shape, bool)) + lo) * FINE_MM
            inball = (np.linalg.norm(pts - m, axis=1) < r).reshape(sub.shape)
            frac = float((sub & inball).sum() / max(inball.sum(), 1))
            if not (0.2 <= frac <= 0.8):
                continue
            mine.append(dict(bone=b.label, bone_name=b.name, kind="erosion", ball_centre_mm=m,
                             surface_point_mm=V[vi].copy(), normal=N[vi].copy(), radius_mm=r, depth_mm=d,
                             ball_fraction_in_bone=frac))
        if len(mine) < sites_per_bone:
            raise RuntimeError(f"{b.name}: placed {len(mine)} of {sites_per_bone} erosion sites")
        log(f"{b.name}: sites " + ", ".join(f"r {s['radius_mm']:.2f} d {s['depth_mm']:.2f}" for s in mine))
        sites += mine
    return sites


def simulate(args, log):
    t0 = time.time()
    subj, names = SUBJECTS[args.subject]
    mesh_dir = os.path.abspath(args.mesh_dir)
    bones = [Bone(n, LABELS[n], os.path.join(mesh_dir, f"{subj}_R_{n}_Mesh.ply")) for n in names]
    ss = np.random.SeedSequence([args.seed, 0x0571E0])
    r_motion, r_sites, r_fields = [np.random.default_rng(s) for s in ss.spawn(3)]
    base_gap = draw_motions(bones, r_motion, args.rotation_deg, args.translation_mm, args.min_gap_mm, log)

    spacing = np.array(args.spacing, float)
    ns = np.rint(spacing / FINE_MM).astype(int)
    if np.any(np.abs(ns * FINE_MM - spacing) > 1e-9):
        raise SystemExit("--spacing must be multiples of 0.1 mm")
    allv = np.concatenate([np.concatenate([b.V, b.moved()]) for b in bones])
    lo, hi = allv.min(axis=0) - args.margin_mm, allv.max(axis=0) + args.margin_mm
    origin = np.floor(lo / spacing) * spacing
    dims = np.ceil((hi - origin) / spacing).astype(int) + 1
    grid = dict(spacing=spacing, origin=origin, dims=dims, ns=ns)
    log(f"grid {dims.tolist()} at {spacing.tolist()} mm")

    eroded = sorted(int(x) for x in r_sites.choice([b.label for b in bones], size=args.eroded_bones, replace=False))
    geo = {}
    for exam in ("baseline", "followup"):
        geo[exam] = {}
        for b in bones:
            V = b.V if exam == "baseline" else b.moved()
            geo[exam][b.label] = bone_geometry(grid, V, b.F, log, f"{exam} {b.name}")
    sites = choose_sites(bones, eroded, r_sites, args.radius_mm, args.depth_frac, args.sites_per_bone,
                         geo["followup"], log)
    oedema = []
    if args.oedema_sites:
        # Texture-only changes for later evaluation: marrow balls of the follow-up whose grey level changes.
        clean = [b for b in bones if b.label not in eroded]
        for k in range(args.oedema_sites):
            b = clean[k % len(clean)]
            box, inside, depth = geo["followup"][b.label]
            deep = np.argwhere(depth > args.cortex_mm + 2.5)
            p = box.origin + deep[int(r_sites.integers(len(deep)))] * FINE_MM
            oedema.append(dict(bone=b.label, bone_name=b.name, kind="oedema", ball_centre_mm=p,
                               radius_mm=float(r_sites.uniform(2.0, 3.0))))

    # Tissue fractions per voxel and exam: cortex, marrow, oedema, pannus (soft tissue = the rest).
    shape = tuple(dims)
    vols = {}
    for exam in ("baseline", "followup"):
        f = {k: np.zeros(shape, np.float32) for k in ("cortex", "marrow", "oedema", "pannus")}
        best = np.zeros(shape, np.float32)
        labels = np.zeros(shape, np.uint8)
        marrow_owner = np.zeros(shape, np.uint8)
        best_marrow = np.zeros(shape, np.float32)
        for b in bones:
            box, inside, depth = geo[exam][b.label]
            bone = inside.copy()
            pannus = np.zeros_like(inside)
            oed = np.zeros_like(inside)
            if exam == "followup":
                for s in sites + oedema:
                    if s["bone"] != b.label:
                        continue
                    lo_ = np.maximum(np.floor((s["ball_centre_mm"] - s["radius_mm"] - box.origin) / FINE_MM), 0)
                    hi_ = np.minimum(np.ceil((s["ball_centre_mm"] + s["radius_mm"] - box.origin) / FINE_MM) + 1,
                                     box.shape)
                    lo_, hi_ = lo_.astype(int), hi_.astype(int)
                    sl = tuple(slice(lo_[a], hi_[a]) for a in range(3))
                    g = np.stack(np.meshgrid(*[np.arange(lo_[a], hi_[a]) for a in range(3)], indexing="ij"), -1)
                    ball = np.linalg.norm(box.origin + g * FINE_MM - s["ball_centre_mm"], axis=-1) < s["radius_mm"]
                    if s["kind"] == "erosion":
                        pannus[sl] |= ball & inside[sl]
                        bone[sl] &= ~ball
                    else:
                        oed[sl] |= ball & inside[sl] & (depth[sl] >= args.cortex_mm)
            cortex = bone & (depth < args.cortex_mm)
            marrow = bone & ~cortex & ~oed
            n = float(np.prod(box.ns))
            sl = tuple(slice(box.c0[a], box.c1[a]) for a in range(3))
            fc, fm = box.reduce(cortex) / n, box.reduce(marrow) / n
            fo, fp = box.reduce(oed & bone) / n, box.reduce(pannus) / n
            f["cortex"][sl] += fc
            f["marrow"][sl] += fm
            f["oedema"][sl] += fo
            f["pannus"][sl] += fp
            fb = fc + fm + fo
            take = (fb >= 0.5) & (fb > best[sl])
            labels[sl][take] = b.label
            best[sl] = np.maximum(best[sl], fb)
            tm = (fm + fo) > best_marrow[sl]
            marrow_owner[sl][tm] = b.label
            best_marrow[sl] = np.maximum(best_marrow[sl], fm + fo)
        total = sum(f.values())
        if float(total.max()) > 1.0 + 1e-5:
            log(f"warning: {exam}: tissue fractions sum to {float(total.max()):.3f} somewhere (bones overlap)")
        vols[exam] = dict(f=f, labels=labels, marrow_owner=marrow_owner)
    for s in sites:
        box, inside, _ = geo["followup"][s["bone"]]
        pts = box.points(inside)
        s["cavity_volume_mm3"] = float((np.linalg.norm(pts - s["ball_centre_mm"], axis=1) < s["radius_mm"]).sum()
                                       * FINE_MM ** 3)

    # Smooth textures: marrow (moves with its bone: evaluated in the baseline frame) and soft tissue (static).
    marrow_field = random_field(r_fields, 24, (1.0, 3.0))
    soft_field = random_field(r_fields, 24, (4.0, 10.0))
    ijk = np.stack(np.meshgrid(*[np.arange(d) for d in dims], indexing="ij"), -1).reshape(-1, 3)
    world = origin + ijk * spacing
    fields = {}
    for exam in ("baseline", "followup"):
        owner = vols[exam]["marrow_owner"].reshape(-1)
        mf = np.zeros(len(world))
        for b in bones:
            sel = owner == b.label
            p = world[sel] if exam == "baseline" else b.to_baseline(world[sel])
            mf[sel] = marrow_field(p)
        fields[exam] = (mf.reshape(shape).astype(np.float32), soft_field(world).reshape(shape).astype(np.float32))

    os.makedirs(args.out, exist_ok=True)
    affine = np.eye(4)
    affine[:3, :3] = np.diag(spacing)
    affine[:3, 3] = origin

    def save(arr, path):
        img = nib.Nifti1Image(arr, affine)
        img.header.set_xyzt_units("mm")
        img.set_qform(affine, code=1)
        img.set_sform(affine, code=1)
        tmp = path + ".tmp.nii.gz"
        nib.save(img, tmp)
        os.replace(tmp, path)

    for exam in ("baseline", "followup"):
        save(vols[exam]["labels"], os.path.join(args.out, f"{exam}_labels.nii.gz"))
    contrasts = args.contrasts.split(",")
    # One noise stream per contrast, from the seed and the contrast's fixed index (not the order asked for).
    noise_rngs = {c: np.random.default_rng(np.random.SeedSequence([args.seed, 0x0571E0, 1 + list(CONTRASTS).index(c)]))
                  for c in contrasts}
    for cname in contrasts:
        c = CONTRASTS[cname]
        os.makedirs(os.path.join(args.out, cname), exist_ok=True)
        for exam in ("baseline", "followup"):
            f = vols[exam]["f"]
            mf, sf = fields[exam]
            soft = np.clip(1.0 - f["cortex"] - f["marrow"] - f["oedema"] - f["pannus"], 0.0, 1.0)
            img = (f["cortex"] * c["cortex"] + f["marrow"] * (c["marrow"] + c["marrow_field"] * mf)
                   + f["oedema"] * c["oedema"] + f["pannus"] * c["pannus"]
                   + soft * (c["soft"] + c["soft_field"] * sf))
            if exam == "followup":
                img = args.followup_gain * img + args.followup_offset
            img = ndimage.gaussian_filter(img.astype(np.float64), sigma=args.blur_vox, mode="nearest")
            rng = noise_rngs[cname]
            sigma = c["noise"] * args.noise_scale
            if c["noise_model"] == "rician":
                img = np.sqrt((img + sigma * rng.normal(size=shape)) ** 2 + (sigma * rng.normal(size=shape)) ** 2)
            else:
                img = img + sigma * rng.normal(size=shape)
            save(np.clip(img, 0.0, 1.0).astype(np.float32), os.path.join(args.out, cname, f"{exam}_image.nii.gz"))

    def jl(x):
        return x.tolist() if isinstance(x, np.ndarray) else x

    truth = dict(
        simulator="bench/followup_sim/simulate.py", subject=args.subject, source_meshes=[b.path for b in bones],
        seed=args.seed, units="world mm (meshes' scanner frame, RAS+ axis-aligned grid); intensities in [0, 1]",
        grid=dict(dims=jl(dims), spacing_mm=jl(spacing), origin_mm=jl(origin)),
        options={k: jl(v) for k, v in vars(args).items() if k not in ("out",)},
        contrasts={k: CONTRASTS[k] for k in contrasts},
        bones=[dict(label=b.label, name=b.name, eroded=b.label in eroded, volume_mm3=b.volume,
                    centroid_mm=jl(b.centroid), rotation_deg=b.angle_deg, translation_mm=float(np.linalg.norm(b.t)),
                    transform_baseline_to_followup=jl(b.matrix().reshape(-1)),
                    baseline_voxels=int((vols["baseline"]["labels"] == b.label).sum()),
                    followup_voxels=int((vols["followup"]["labels"] == b.label).sum())) for b in bones],
        baseline_gaps_mm={f"{a}-{b}": g for (a, b), g in base_gap.items()},
        eroded_bones=eroded, clean_bones=[b.label for b in bones if b.label not in eroded],
        sites=[{k: jl(v) for k, v in s.items()} for s in sites],
        oedema_sites=[{k: jl(v) for k, v in s.items()} for s in oedema],
        seconds=time.time() - t0)
    tmp = os.path.join(args.out, "truth.json.tmp")
    with open(tmp, "w") as fh:
        json.dump(truth, fh, indent=1)
    os.replace(tmp, os.path.join(args.out, "truth.json"))
    log(f"done in {time.time() - t0:.1f} s")
    return truth


def parser():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--subject", choices=sorted(SUBJECTS), required=True)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", required=True)
    p.add_argument("--mesh-dir", default=MESH_DIR_DEFAULT)
    p.add_argument("--spacing", type=float, nargs=3, default=[0.4, 0.4, 0.4], help="voxel size, mm")
    p.add_argument("--contrasts", default="t1,stir,ct")
    p.add_argument("--rotation-deg", type=float, nargs=2, default=[2.0, 4.0])
    p.add_argument("--translation-mm", type=float, nargs=2, default=[0.5, 1.2])
    p.add_argument("--min-gap-mm", type=float, default=0.5, help="closest approach of two moved bones")
    p.add_argument("--eroded-bones", type=int, default=2)
    p.add_argument("--sites-per-bone", type=int, default=2)
    p.add_argument("--radius-mm", type=float, nargs=2, default=[1.6, 2.4])
    p.add_argument("--depth-frac", type=float, nargs=2, default=[1.0, 1.0],
                   help="cavity depth / radius (1: the ball is centred on the surface)")
    p.add_argument("--oedema-sites", type=int, default=0, help="texture-only marrow changes on clean bones")
    p.add_argument("--cortex-mm", type=float, default=0.8)
    p.add_argument("--blur-vox", type=float, default=0.6, help="Gaussian PSF sigma in voxels")
    p.add_argument("--noise-scale", type=float, default=1.0, help="multiplies each contrast's noise sigma")
    p.add_argument("--followup-gain", type=float, default=1.0)
    p.add_argument("--followup-offset", type=float, default=0.0)
    p.add_argument("--margin-mm", type=float, default=6.0)
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv=None):
    args = parser().parse_args(argv)

    def log(msg):
        if not args.quiet:
            print(f"[sim {args.subject} s{args.seed}] {msg}", file=sys.stderr, flush=True)

    simulate(args, log)


if __name__ == "__main__":
    main()
