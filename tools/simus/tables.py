#!/usr/bin/env python3
"""The SIMUS tables of docs/simus.md from the tests' printed lines.

    cargo test -p sonoservo-tests --test it simus -- --nocapture --test-threads 1 2>&1 \\
        | python3 tools/simus/tables.py

prints, for each set of frames (the whole-aperture set, then the frames
named `dynamic/…`), four markdown tables: the extraction per frame, the
extraction under depth ramps (per ramp: the frames that meet the goals),
and the synthesiser against SIMUS (whole frame at 2–3 cm, then the
speckle's size by depth: the mean, smallest and largest over the frames,
mm). The rows come in the frames' order.
"""

import re
import sys

EXTRACT = re.compile(
    r"^(\S+) \((.*)\): (\d+) of 20 rays, widest gap (\d+) rays, median ([0-9.]+) px, "
    r"p95 ([0-9.]+) px, fitted section within ([0-9.]+) mm$"
)
SPECKLE = re.compile(r"^\| (\S+) (SIMUS|ours, default|ours, task2-bmode-simus(?:-dynamic)?) \| (.*) \|$")
BY_DEPTH = re.compile(r"^by depth \| (\S+) (SIMUS|ours, default|ours, task2-bmode-simus(?:-dynamic)?) \| (.*) \|$")

SOURCES = {
    "first pass alone": "SIMUS, first pass alone (the default)",
    "from a seed": "**SIMUS, weak edges**",
    "flattened": "SIMUS, flattened (no ramp)",
    "ours, default, from a seed": "ours (default PSF)",
    "ours, task2-bmode-simus, from a seed": "ours (task2-bmode-simus)",
    "ours, task2-bmode-simus-dynamic, from a seed": "ours (task2-bmode-simus-dynamic)",
    "sweep, from a seed": "SIMUS, sweep, from a seed",
    "sweep, tracked": "**SIMUS, sweep, tracked**",
}
GOAL = "| goal | | ≥ 19 | ≤ 2 | ≤ 1 px | ≤ 3 px | 0.5 mm |"


def mm(v):
    return "over 5 mm" if float(v) >= 5.0 else f"{v} mm"


def code(source):
    """The scenario names in `source` as code."""
    return re.sub(r"(task2-bmode-simus(?:-dynamic)?)", r"`\1`", source)


def split(frame):
    """(set, frame's name): the set is what the name starts with before
    a slash (`dynamic/lesion-1`), "" for the whole-aperture set."""
    head, _, tail = frame.rpartition("/")
    return head, tail


def main():
    extract, ramps, speckle, depth = [], [], [], []
    for line in sys.stdin:
        line = line.rstrip("\n")
        # Lines of parallel tests can share a line's start; keep the tail.
        starts = [i for h in ("dynamic/", "lesion-", "sweep-", "tilt-", "convex-") for i in [line.rfind(h)] if i > 0]
        for i in sorted(starts):
            if EXTRACT.match(line[i:]) and not line[i - 1] == "/":
                line = line[i:]
                break
        m = EXTRACT.match(line)
        if m:
            frame, what, *vals = m.groups()
            group, frame = split(frame)
            cells = f"{vals[0]} | {vals[1]} | {vals[2]} px | {vals[3]} px | {mm(vals[4])}"
            if what.startswith("gain"):
                covers = int(vals[0]) >= 19 and int(vals[1]) <= 2
                accurate = float(vals[2]) <= 1 and float(vals[3]) <= 3 and float(vals[4]) <= 0.5
                ramps.append((group, what, frame, covers, covers and accurate))
            else:
                extract.append((group, what, f"| {frame} | {code(SOURCES.get(what, what))} | {cells} |"))
            continue
        m = SPECKLE.match(line)
        if m:
            frame, source, rest = m.groups()
            group, frame = split(frame)
            v = [x.strip() for x in rest.split("|")]
            name = frame if source == "SIMUS" else ""
            db = lambda x: x.replace("-", "−") + " dB"
            speckle.append((group,
                f"| {name} | {code(source)} | {v[0]} mm | {v[1]} mm | {v[2]} | {db(v[3])} | {db(v[4])} | {db(v[5])} |"
            ))
            continue
        m = BY_DEPTH.match(line)
        if m:
            frame, source, rest = m.groups()
            group, name = split(frame)
            sizes = [tuple(map(float, x.split("/"))) for x in rest.split("|")]
            probe = "C5-2v" if name.startswith("convex-") else "L11-5v"
            depth.append((group, f"{code(source)}, {probe}", sizes))
    for group in dict.fromkeys([g for g, *_ in extract] + [g for g, *_ in speckle]):
        print(f"#### {group or 'whole aperture'}")
        print()
        rows = [(w, r) for g, w, r in extract if g == group]
        if rows:
            print("| frame | frames and extraction | rays with an edge | widest gap, rays | median | p95 | fitted section within |")
            print("| --- | --- | --- | --- | --- | --- | --- |")
            print("\n".join([r for w, r in rows if not w.startswith("sweep,")] + [r for w, r in rows if w.startswith("sweep,")]))
            print(GOAL)
            print()
        rows = [r[1:] for r in ramps if r[0] == group]
        if rows:
            print("| SIMUS frames, gain top → bottom | coverage goals met | every goal met | on |")
            print("| --- | --- | --- | --- |")
            for how in dict.fromkeys(w for w, *_ in rows):
                these = [r for r in rows if r[0] == how]
                good = [f for _, f, _, g in these if g]
                print(
                    f"| {how} | {sum(r[2] for r in these)} of {len(these)} | {len(good)} of {len(these)} | "
                    f"{', '.join(good) or '—'} |"
                )
            print()
        rows = [r for g, r in speckle if g == group]
        if rows:
            print("| frame | source | axial FWHM | lateral FWHM | mean/std | contrast | upper half | lower half |")
            print("| --- | --- | --- | --- | --- | --- | --- | --- |")
            print("\n".join(rows))
            print()
        rows = [(src, v) for g, src, v in depth if g == group]
        if rows:
            print("| source (frames) | 1.2–2 cm deep, axial | lateral | 2–3 cm, axial | lateral | 3–3.8 cm, axial | lateral |")
            print("| --- | --- | --- | --- | --- | --- | --- |")
            for src in dict.fromkeys(s for s, _ in rows):
                these = [v for s, v in rows if s == src]
                cells = []
                for band in range(3):
                    for k in range(2):
                        vals = [r[band][k] for r in these]
                        cells.append(f"{sum(vals) / len(vals):.3f} ({min(vals):.3f}–{max(vals):.3f})")
                print(f"| {src} ({len(these)}) | " + " | ".join(cells) + " |")
            print()


if __name__ == "__main__":
    main()
