"""An OpenIGTLink recording written by pyigtl, registered by sonoservo.

pyigtl packs a rendered sweep (`sonoservo render --sweep`: PNG frames,
poses.csv, truth.json) into one file of messages back to back: per frame a
TRANSFORM "ProbeToBase" (bMs, mm, 1 ms after the image), a STRING of
another device and the IMAGE "Image" (its matrix in the probe frame, mm),
then an IMAGE with no pose near it. `sonoservo register --igtl` of that
file must give the registration `sonoservo register poses.csv` gives.

Usage: python recording.py SONOSERVO_BINARY SWEEP_DIR
"""

import json
import subprocess
import sys

import numpy as np
import pyigtl
from PIL import Image

sonoservo, sweep = sys.argv[1], sys.argv[2]
truth = json.load(open(f"{sweep}/truth.json"))
m = truth["mapping"]
sx, sy = m["sx"] * 1e3, m["sy"] * 1e3  # mm per pixel
ixc, iyc = m["ixc"], m["iyc"]
rows = [line.strip().split(",") for line in open(f"{sweep}/poses.csv")][1:]


def rotation(roll, pitch, yaw):
    """R = Rz(yaw)·Ry(pitch)·Rx(roll), as the pose CSV states."""
    cr, sr, cp, sp, cy, sy_ = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw))
    rz = np.array([[cy, -sy_, 0], [sy_, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


# Pixel (i, j) is at x = (i − ixc)·sx, y = (j − iyc)·sy in the probe
# frame; pyigtl's matrix origin is the first voxel's position.
ijk = np.array([[sx, 0, 0, -ixc * sx], [0, sy, 0, -iyc * sy], [0, 0, 1.0, 0], [0, 0, 0, 1]])
path = f"{sweep}/sweep.igtl"
with open(path, "wb") as f:
    for k, row in enumerate(rows):
        pixels = np.asarray(Image.open(f"{sweep}/{row[0]}"), dtype=np.uint8)
        h, w = pixels.shape
        t = [float(v) for v in row[1:]]
        pose = np.eye(4)
        pose[:3, :3] = rotation(*t[3:])
        pose[:3, 3] = np.array(t[:3]) * 1e3
        stamp = 1000.0 + 0.04 * k
        f.write(pyigtl.TransformMessage(pose, timestamp=stamp + 0.001, device_name="ProbeToBase").pack())
        f.write(pyigtl.StringMessage(f"frame {k}", timestamp=stamp, device_name="Text").pack())
        image = pyigtl.ImageMessage(pixels.reshape(1, h, w), ijk_to_world_matrix=ijk, timestamp=stamp, device_name="Image")
        f.write(image.pack())
    late = pyigtl.ImageMessage(pixels.reshape(1, h, w), ijk_to_world_matrix=ijk, timestamp=2000.0, device_name="Image")
    f.write(late.pack())


def register(*args):
    out = subprocess.run([sonoservo, "register", *args, "--json"], capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"recording: sonoservo register {' '.join(args)} failed: {out.stderr}")
    return json.loads(out.stdout), out.stderr


from_csv, _ = register(f"{sweep}/poses.csv")
from_igtl, warning = register("--igtl", path)
failures = []


def check(what, ok):
    print(f"recording: {what}: {'ok' if ok else 'FAILED'}")
    if not ok:
        failures.append(what)


check("10 frames paired", len(from_igtl["frames"]) == len(rows) == 10)
check(f"the image without a pose reported ({warning.strip()})", warning.strip().endswith("left out: 1"))
# A surface has four descriptions (docs/registration.md, "The egg's
# symmetry"): the recording's is compared as the one of them whose
# rotation is closest to the CSV's.
def described(r):
    e, t = r["egg"], r["b_m_o"]
    return [e[p] for p in "abcd"], np.array(t["translation"]), rotation(*t["rpy"])


def rpy(m):
    return np.arctan2(m[2, 1], m[2, 2]), np.arcsin(-m[2, 0]), np.arctan2(m[1, 0], m[0, 0])


(ea, ta, ra), (eb, tb, rb) = described(from_csv), described(from_igtl)
options = []
for angle, swap in [(0.0, False), (np.pi, False), (np.pi / 2, True), (-np.pi / 2, True)]:
    egg = [eb[0], eb[2], eb[1], eb[3]] if swap else eb
    turned = rb @ rotation(angle, 0.0, 0.0)
    options.append((np.arccos(np.clip((np.trace(turned.T @ ra) - 1) / 2, -1, 1)), egg, turned))
_, eb, rb = min(options, key=lambda o: o[0])
for k, p in enumerate("abcd"):
    check(f"egg {p}: {eb[k]:.6e} m against {ea[k]:.6e} m", abs(ea[k] - eb[k]) <= 1e-4 * abs(ea[k]))
for i, (a, b) in enumerate(zip(ta, tb)):
    check(f"bMo t{i}: {b:.6e} m against {a:.6e} m", abs(a - b) <= 1e-6)
for i, (a, b) in enumerate(zip(rpy(ra), rpy(rb))):
    check(f"bMo rpy{i}: {b:.6e} rad against {a:.6e} rad", abs(a - b) <= 1e-5)
if failures:
    sys.exit(f"recording: {len(failures)} checks failed")
print("recording: every check passed")
