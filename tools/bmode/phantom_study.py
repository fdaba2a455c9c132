#!/usr/bin/env python3
"""The loop on images over phantoms and depth gains (docs/bmode.md).

Runs `sonoservo run` on copies of a B-mode scenario with
`measurement.seed` = the phantom, `measurement.depth_gain_db` = each gain
and any `--key TABLE.KEY=VALUE`, and prints one row per gain: the runs at
the goal (0.05 cm and 0.5°), the medians and the worst, and each run's
end (cm/°). The convex rows of docs/bmode.md are the linear file with
task2-bmode-convex.toml's two differences:

    cargo build --release
    python3 tools/bmode/phantom_study.py scenarios/task2-bmode-simus.toml \
        --phantoms 8 --gains 0 -10 10 -20 20
    python3 tools/bmode/phantom_study.py scenarios/task2-bmode-simus.toml \
        --phantoms 5 --gains 0 -10 10 -20 20 --key measurement.convex=true \
        --key 'control.watchdog={ max_overshoot = 1000.0, growth_steps = 0 }'
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile

ROW = re.compile(r"^(\S+)\s+.*?\s(\d+)\s+([0-9.eE+-]+)\s+([0-9.eE+-]+)\s+[0-9.eE+-]+\s+[0-9.eE+-]+\s+[0-9.eE+-]+\s+\S+\s*$")


def set_key(text, table, key, value):
    """`text` with `key = value` in `[table]` (replacing the key's line)."""
    head, sep, rest = text.partition(f"[{table}]")
    if not sep:
        sys.exit(f"the scenario has no [{table}] table")
    lines = [l for l in rest.splitlines() if not re.match(rf"\s*{re.escape(key)}\s*=", l)]
    return head + sep + f"\n{key} = {value}" + "\n".join(lines) + "\n"


def variant(text, name, seed, gain, keys):
    """The scenario text with its name and the keys set."""
    text = re.sub(r'^name = ".*"$', f'name = "{name}"', text, count=1, flags=re.M)
    for table, key, value in [("measurement", "seed", seed), ("measurement", "depth_gain_db", gain)] + keys:
        text = set_key(text, table, key, value)
    return text


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--phantoms", type=int, default=8)
    p.add_argument("--gains", type=float, nargs="+", default=[0.0])
    p.add_argument("--key", action="append", default=[], help="TABLE.KEY=VALUE, set in every copy")
    p.add_argument("--bin", default="target/release/sonoservo")
    args = p.parse_args()
    text = open(args.scenario).read()
    keys = []
    for k in args.key:
        path, _, value = k.partition("=")
        table, _, key = path.partition(".")
        if not (table and key and value):
            p.error(f"--key {k}: not TABLE.KEY=VALUE")
        keys.append((table, key, value))
    with tempfile.TemporaryDirectory() as tmp:
        for gain in args.gains:
            files = []
            for seed in range(1, args.phantoms + 1):
                name = f"p{seed}"
                path = os.path.join(tmp, f"{name}.toml")
                with open(path, "w") as f:
                    f.write(variant(text, name, seed, gain, keys))
                files.append(path)
            out = subprocess.run(
                [args.bin, "run", *files, "--out", os.path.join(tmp, "out")],
                capture_output=True, text=True,
            )
            if out.returncode != 0:
                sys.exit(out.stderr)
            ends = {}
            for line in out.stdout.splitlines():
                m = ROW.match(line)
                if m and m.group(1) in {f"p{s}" for s in range(1, args.phantoms + 1)}:
                    ends[m.group(1)] = (float(m.group(3)), float(m.group(4)))
            if len(ends) != args.phantoms:
                sys.exit(f"parsed {len(ends)} of {args.phantoms} runs:\n{out.stdout}")
            pos = [e[0] for e in ends.values()]
            rot = [e[1] for e in ends.values()]
            at_goal = sum(1 for t, r in ends.values() if t <= 0.05 and r <= 0.5)
            print(
                f"gain {gain:+g} dB: {at_goal} of {args.phantoms} at the goal; "
                f"medians {statistics.median(pos):.3f} cm, {statistics.median(rot):.2f}°; "
                f"worst {max(pos):.3f} cm, {max(rot):.2f}°; "
                + " ".join(f"{k} {t:.3f}/{r:.2f}" for k, (t, r) in sorted(ends.items()))
            )


if __name__ == "__main__":
    main()
