#!/usr/bin/env python3
"""B-mode frames of egg sections from a physical ultrasound simulator.

SIMUS (pymust, the Python port of D. Garcia's MUST toolbox) simulates the
RF signals of a real probe insonifying scatterers; DAS beamforms them. The
frames are what sonoservo's synthesiser is checked against: no code of
ours makes them. Each frame is an 8-bit PNG with a JSON sidecar (probe,
pixel mapping of eq. 1, true sMo, egg), so the tests need no Python.

    pip install -r tools/simus/requirements.txt
    python3 tools/simus/make_frames.py --out tests/data/simus [--quick]

Conventions (as sonoservo's): the image plane is the probe frame's z = 0,
x lateral, y = -depth (m); sMo maps object points into the probe frame,
R = Rz(yaw)·Ry(pitch)·Rx(roll); the egg is eq. 5,
x²/a² + (y²/b² + z²/c²)·(1 + (d² + 2dx)/a²) = 1.
"""

import argparse
import json
import math
import os
import time

import numpy as np
import pymust
from PIL import Image


def rotation_from_rpy(roll, pitch, yaw):
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rpy_from_rotation(r):
    """The roll, pitch, yaw of R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    return (math.atan2(r[2, 1], r[2, 2]), math.asin(-max(-1.0, min(1.0, r[2, 0]))), math.atan2(r[1, 0], r[0, 0]))


def egg_value(egg, p):
    """Eq. 5 at object points p (3×N): < 0 inside."""
    a, b, c, d = egg
    x, y, z = p
    return x * x / a**2 + (y * y / b**2 + z * z / c**2) * (1 + (d * d + 2 * d * x) / a**2) - 1


def inside(egg, s_m_o, x, y):
    """Whether image points (x, y) (m, probe frame) lie in the egg."""
    r, t = s_m_o
    sp = np.vstack([x, y, np.zeros_like(x)])
    op = r.T @ (sp - t[:, None])
    return egg_value(egg, op) < 0


def convex_geometry(param):
    """A convex array's (radius, apothem, half sector): the centre of
    curvature is at z = -apothem in pymust's frame (z = 0 on the chord
    of the face), the apex element at z = radius - apothem. None for a
    linear array."""
    radius = param.get("radius", math.inf)
    if not math.isfinite(radius):
        return None
    xe, ze, the, h = param.getElementPositions()
    return radius, float(h.ravel()[0]), float(np.abs(the).max())


def receive_f_number(value, param):
    """`--fnumber`'s value for pymust: a number, or None for "auto" (the
    f-number pymust derives from the element directivity)."""
    return None if value == "auto" else float(value)


def frame(egg, s_m_o, args, rng):
    """One compounded plane-wave frame, beamformed with each receive
    f-number of `args.fnumbers`: ([8-bit image per f-number], the
    f-numbers used, pixel mapping, scatterers)."""
    param = pymust.getparam(args.probe)
    param.fs = 4 * param.fc
    convex = convex_geometry(param)
    half = (param.Nelements - 1) / 2 * param.pitch
    x0, x1 = (-half, half) if args.width is None else (-args.width / 2, args.width / 2)
    # Depths below the face: a linear array's face is pymust's z = 0, a
    # convex array's apex z = radius - apothem.
    apex = 0.0 if convex is None else convex[0] - convex[1]
    z0, z1 = (d + apex for d in args.depth)
    # Scatterers uniform over the field of view, a density per resolution
    # cell (λ/2 axially by the pitch laterally, a lower bound of the PSF);
    # amplitudes Gaussian, 1 outside the egg, the synthesiser's 0.3 inside.
    lam = 1540.0 / param.fc
    cell = (lam / 2) * param.pitch
    n = int(args.density * (x1 - x0) * (z1 - z0) / cell)
    xs = rng.uniform(x0, x1, n)
    zs = rng.uniform(z0, z1, n)
    rc = rng.standard_normal(n)
    # The image plane's y is minus the depth below the face (sonoservo's
    # convex arrays: the apex at the origin, the centre of curvature above).
    rc[inside(egg, s_m_o, xs, apex - zs)] *= args.echogenicity
    if convex is not None:
        # Only the scatterers in the sector: the others are not imaged.
        keep = in_sector(convex, xs, zs)
        xs, zs, rc = xs[keep], zs[keep], rc[keep]
        n = len(xs)
    # The image grid: the frame's pixels (eq. 1).
    cols, rows = args.size
    xi, zi = np.meshgrid(np.linspace(x0, x1, cols), np.linspace(z0, z1, rows))
    iq_sums = [np.zeros(xi.shape, dtype=complex) for _ in args.fnumbers]
    used = [None] * len(args.fnumbers)
    opts = pymust.utils.Options()
    if args.db_thresh is not None:
        opts.dBThresh = args.db_thresh
    if args.element_splitting is not None:
        opts.ElementSplitting = args.element_splitting
    for tilt in args.angles:
        # A convex array's zero delays send a diverging wave.
        delays = pymust.txdelay(param, math.radians(tilt))
        rf = pymust.simus(xs, zs, rc, delays, param, opts)[0]
        iq = pymust.rf2iq(rf, param)
        # One RF simulation, beamformed with each receive aperture: 0 is
        # the whole aperture at every depth (pymust's default), "auto" the
        # f-number of the element directivity, as a scanner's dynamic
        # aperture keeps the elements that see the point.
        for k, value in enumerate(args.fnumbers):
            bf = pymust.getparam(args.probe)
            bf.fs = param.fs
            bf.fnumber = receive_f_number(value, bf)
            m = pymust.dasmtx(iq, xi, zi, delays, bf)
            iq_sums[k] += (m @ iq.flatten(order="F")).reshape(xi.shape, order="F")
            used[k] = float(bf.fnumber)
    images = [pymust.bmode(iq_sum, args.dynamic_range).astype(np.uint8) for iq_sum in iq_sums]
    if convex is not None:
        for image in images:
            image[~in_sector(convex, xi, zi)] = 0
    sx = (x1 - x0) / (cols - 1)
    sy = -(z1 - z0) / (rows - 1)  # rows grow with depth, y = -depth
    # Eq. 1, u = x/sx + ixc and v = y/sy + iyc: column 0 at x0, row 0 at
    # y = -(z0 - apex).
    mapping = {"sx": sx, "sy": sy, "ixc": -x0 / sx, "iyc": (z0 - apex) / sy}
    return images, used, mapping, n


def in_sector(convex, x, z):
    """Whether points (pymust's x, z) lie in a convex array's sector."""
    radius, apothem, half = convex
    rho = np.hypot(x, z + apothem)
    return (rho >= radius) & (np.abs(np.arctan2(x, z + apothem)) <= half)


def views(args):
    """The paper's egg at the desired view and along the task-2 path, then
    random eggs and views from the seed (cm and degrees, as the paper)."""
    cm, deg = 0.01, math.pi / 180
    paper = (0.02, 0.03, 0.025, 0.007)
    out = []
    desired = np.array([-1.0, -4.0, 0.3]) * cm, np.array([-20.0, 30.0, -40.0]) * deg
    for k in range(args.path_views):
        s = k / max(args.path_views - 1, 1)
        # From 1 cm / 10° off (a straight interpolation of the parameters).
        t = desired[0] + (1 - s) * np.array([0.6, -0.3, -0.2]) * cm
        r = desired[1] + (1 - s) * np.array([4.0, 8.0, 6.0]) * deg
        out.append((f"paper-{k}", paper, t, r))
    rng = np.random.default_rng(args.seed)
    while len(out) < args.path_views + args.random_views:
        egg = (
            rng.uniform(1.4, 2.6) * cm,
            rng.uniform(2.0, 3.4) * cm,
            rng.uniform(1.6, 2.8) * cm,
            0.0,
        )
        egg = (egg[0], egg[1], egg[2], rng.uniform(0.15, 0.45) * egg[0])
        t = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-3.5, -2.5), rng.uniform(-0.5, 0.5)]) * cm
        r = rng.uniform(-40, 40, 3) * deg
        rot = rotation_from_rpy(*r)
        # Keep views whose section is in the field of view: the centre
        # column at 2–5 cm depth inside the egg, and (with --whole) the
        # whole section in the field.
        depth = np.linspace(0.02, 0.05, 50)
        if inside(egg, (rot, t), np.zeros(50), -depth).sum() >= 10 and (
            not args.whole or in_field(egg, t, r, args)
        ):
            out.append((f"random-{len(out) - args.path_views}", egg, t, r))
    return out


def in_field(egg, t, r, args):
    """Whether the section lies in the frame's field (its rectangle and,
    for a convex array, its sector) with 3 mm to spare."""
    param = pymust.getparam(args.probe)
    convex = convex_geometry(param)
    apex = 0.0 if convex is None else convex[0] - convex[1]
    half = (param.Nelements - 1) / 2 * param.pitch
    x0, x1 = (-half, half) if args.width is None else (-args.width / 2, args.width / 2)
    z0, z1 = args.depth
    xs, zs = np.meshgrid(np.linspace(x0, x1, 161), np.linspace(z0, z1, 161))
    ins = inside(egg, (rotation_from_rpy(*r), t), xs.ravel(), -zs.ravel())
    if ins.sum() < 50:
        return False
    x, z = xs.ravel()[ins], zs.ravel()[ins]
    m = 0.003
    if not (x.min() > x0 + m and x.max() < x1 - m and z.min() > z0 + m and z.max() < z1 - m):
        return False
    if convex is None:
        return True
    radius, apothem, half_angle = convex
    # 3 mm inside the sector's edges.
    shrunk = (radius + m, apothem, half_angle - m / (radius + z.max()))
    return bool(in_sector(shrunk, x, z + apex).all())


def small_views(args):
    """Small lesions for the linear probe (its 3.8 cm aperture): a sweep of
    frames 1 mm apart through one egg (for tracking), then other eggs, all
    sections inside the field with 3 mm to spare (cm and degrees)."""
    cm, deg = 0.01, math.pi / 180
    rng = np.random.default_rng(args.seed)
    x0, x1 = -args.width / 2, args.width / 2
    z0, z1 = args.depth
    xs, zs = np.meshgrid(np.linspace(x0, x1, 121), np.linspace(z0, z1, 121))
    out = []

    def fits(egg, t, r):
        ins = inside(egg, (rotation_from_rpy(*r), t), xs.ravel(), -zs.ravel())
        if ins.sum() < 50:
            return False
        x, z = xs.ravel()[ins], zs.ravel()[ins]
        m = 0.003
        return x.min() > x0 + m and x.max() < x1 - m and z.min() > z0 + m and z.max() < z1 - m

    eggs = 0
    while len(out) < args.sweep_views + args.random_views:
        a = rng.uniform(0.6, 1.0) * cm
        egg = (a, rng.uniform(0.8, 1.3) * cm, rng.uniform(0.7, 1.1) * cm, rng.uniform(0.15, 0.45) * a)
        t = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-2.8, -2.2), rng.uniform(-0.2, 0.2)]) * cm
        r = rng.uniform(-40, 40, 3) * deg
        if eggs == 0:
            # The sweep: the plane moved along its normal, 1 mm a frame.
            sweep = [(t + np.array([0, 0, k * 0.1 * cm]), r) for k in range(args.sweep_views)]
            if all(fits(egg, tk, rk) for tk, rk in sweep):
                out += [(f"sweep-{k}", egg, tk, rk) for k, (tk, rk) in enumerate(sweep)]
                eggs += 1
        elif fits(egg, t, r):
            out.append((f"lesion-{eggs}", egg, t, r))
            eggs += 1
    # The sweep's egg seen from other orientations, the plane turned about
    # the lateral axis (out of plane) or the beam axis, through the
    # section's centre, for an estimator that needs more than parallel
    # planes: after every other frame, so the set's seeds do not change.
    if args.tilt_views and args.sweep_views:
        _, egg, t0, r0 = out[0]
        rot0 = rotation_from_rpy(*r0)
        ins = inside(egg, (rot0, t0), xs.ravel(), -zs.ravel())
        c = np.array([xs.ravel()[ins].mean(), -zs.ravel()[ins].mean(), 0.0])
        turns = [("x", 10.0), ("x", -10.0), ("y", 15.0), ("y", -15.0), ("x", 20.0), ("y", 30.0)]
        k = 0
        for axis, angle in turns[: args.tilt_views]:
            a = math.radians(angle)
            q = rotation_from_rpy(a, 0, 0) if axis == "x" else rotation_from_rpy(0, a, 0)
            # The probe turned by q about c: s'Mo = q⁻¹·(sMo − c) + c.
            rot = q.T @ rot0
            t = q.T @ (t0 - c) + c
            r = np.array(rpy_from_rotation(rot))
            if fits(egg, t, r):
                k += 1
                out.append((f"tilt-{k}", egg, t, r))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--probe", default="L11-5v")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--path-views", type=int, default=8)
    p.add_argument("--random-views", type=int, default=8)
    p.add_argument("--density", type=float, default=10.0, help="scatterers per resolution cell")
    p.add_argument("--echogenicity", type=float, default=0.3)
    p.add_argument("--angles", type=float, nargs="+", default=[-5.0, 0.0, 5.0])
    p.add_argument("--depth", type=float, nargs=2, default=[0.01, 0.06])
    p.add_argument("--size", type=int, nargs=2, default=[384, 500], help="columns rows")
    p.add_argument("--dynamic-range", type=float, default=50.0)
    p.add_argument("--quick", action="store_true", help="a tiny frame to check the tool (minutes, not hours)")
    p.add_argument("--set", choices=["paper", "small"], default="paper",
                   help="paper: the paper's egg and random eggs (wider than the L11-5v's aperture); "
                        "small: 1-2 cm lesions that fit it, a sweep and other eggs")
    p.add_argument("--whole", action="store_true",
                   help="--set paper: keep only random views whose whole section is in the field")
    p.add_argument("--sweep-views", type=int, default=4)
    p.add_argument("--tilt-views", type=int, default=0,
                   help="--set small: the sweep's egg from up to 6 other orientations (tilt-1, ...)")
    p.add_argument("--width", type=float, default=None, help="lateral field, m (default: the aperture)")
    p.add_argument("--db-thresh", type=float, default=None, help="SIMUS's spectral threshold, dB (default -100)")
    p.add_argument("--element-splitting", type=int, default=None, help="SIMUS's sub-elements per element")
    p.add_argument("--fnumber", default="0",
                   help="the receive f-number of DAS for --out: a number (0, pymust's default: the whole "
                        "aperture at every depth) or auto (from the element directivity)")
    p.add_argument("--also", nargs=2, action="append", default=[], metavar=("FNUMBER", "DIR"),
                   help="also beamform the same RF with FNUMBER into DIR (repeatable)")
    p.add_argument("--prefix", default="", help="put before every frame's name (files and --only)")
    p.add_argument("--only", nargs="+", default=None,
                   help="make only these frames (names), in this order; each keeps its seed in the full set")
    args = p.parse_args()
    if args.quick:
        args.path_views, args.random_views = 1, 0
        args.density, args.angles, args.size = 0.5, [0.0], [96, 125]
    args.fnumbers = [args.fnumber] + [f for f, _ in args.also]
    args.outs = [args.out] + [d for _, d in args.also]
    for value in args.fnumbers:
        if value != "auto":
            try:
                float(value)
            except ValueError:
                p.error(f"--fnumber/--also: {value} is neither a number nor auto")
    for out in args.outs:
        os.makedirs(out, exist_ok=True)
    if args.set == "small" and args.width is None:
        args.width = 0.03
    chosen = list(enumerate(small_views(args) if args.set == "small" else views(args)))
    chosen = [(i, (args.prefix + name, *rest)) for i, (name, *rest) in chosen]
    if args.only is not None:
        by_name = {c[1][0]: c for c in chosen}
        missing = [n for n in args.only if n not in by_name]
        if missing:
            p.error(f"no such frames in the set: {missing}")
        chosen = [by_name[n] for n in args.only]
    convex = convex_geometry(pymust.getparam(args.probe))
    for i, (name, egg, t, rpy) in chosen:
        rng = np.random.default_rng(args.seed * 1000 + i)
        start = time.time()
        images, used, mapping, n = frame(egg, (rotation_from_rpy(*rpy), t), args, rng)
        for img, f_number, out in zip(images, used, args.outs):
            save(out, name, img, f_number, mapping, n, egg, t, rpy, args, convex, args.seed * 1000 + i)
        print(f"{name}: {n} scatterers, {time.time() - start:.0f} s", flush=True)


def save(out, name, img, f_number, mapping, n, egg, t, rpy, args, convex, seed):
    """The frame's PNG and its JSON truth in `out`."""
    Image.fromarray(img).save(os.path.join(out, f"{name}.png"))
    meta = {
        "simulator": f"pymust {pymust.__version__ if hasattr(pymust, '__version__') else '0.1.9'} SIMUS + DAS",
        "probe": args.probe,
        "convex": None if convex is None else {
            "radius_m": convex[0],
            "apothem_m": convex[1],
            "sector_rad": 2 * convex[2],
        },
        "plane_wave_angles_deg": args.angles,
        "scatterers": n,
        "field_m": {"width": args.width, "depth": args.depth},
        "simus_options": {"dBThresh": args.db_thresh, "ElementSplitting": args.element_splitting},
        "receive_f_number": f_number,
        "echogenicity_inside": args.echogenicity,
        "dynamic_range_db": args.dynamic_range,
        "pixel_mapping": mapping,
        "s_m_o": {"translation_m": list(map(float, t)), "rpy_rad": list(map(float, rpy))},
        "egg_m": {"a": egg[0], "b": egg[1], "c": egg[2], "d": egg[3]},
        "seed": seed,
    }
    with open(os.path.join(out, f"{name}.json"), "w") as f:
        json.dump(meta, f, indent=2)


if __name__ == "__main__":
    main()
