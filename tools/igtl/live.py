#!/usr/bin/env python3
"""sonoservo's OpenIGTLink link against pyigtl over TCP, both ways.

1. pyigtl's client reads what sonoservo sends (header versions 1 and 2):
   the IMAGE's pixels, spacing and origin, the TRANSFORM's matrix, the
   STRING.
2. pyigtl's server streams IMAGE (version 2, with metadata), TRANSFORM and
   STRING; sonoservo's link reads them: size, pixels, the pixel mapping
   (eq. 1) from the image's matrix, the matrix, the text.

    python3 tools/igtl/live.py PATH/TO/igtl_peer
"""

import subprocess
import sys
import time

import numpy as np
import pyigtl

peer = sys.argv[1]
COLS, ROWS = 64, 48
failures = []


def check(what, ok):
    print(f"live: {'ok  ' if ok else 'FAIL'} {what}")
    if not ok:
        failures.append(what)


def free_port():
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


# 1. sonoservo sends, pyigtl reads.
expected = np.fromfunction(lambda j, i: (7 * i + 13 * j) % 256, (ROWS, COLS), dtype=int).astype(np.uint8)
for version in (1, 2):
    port = free_port()
    proc = subprocess.Popen([peer, "send", str(port), str(version)], stdout=subprocess.PIPE, text=True)
    proc.stdout.readline()  # "listening"
    client = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=port)
    img = client.wait_for_message("Image", timeout=10)
    tf = client.wait_for_message("ProbeToBase", timeout=10)
    st = client.wait_for_message("Seed", timeout=10)
    client.stop()
    proc.wait(timeout=30)
    check(f"v{version} IMAGE arrives", img is not None)
    if img is not None:
        vox = np.asarray(img.image)
        check(f"v{version} IMAGE pixels ({vox.shape})", vox.reshape(ROWS, COLS).tolist() == expected.tolist())
        m = img.ijk_to_world_matrix
        # 0.2 mm columns along x, 0.3 mm rows along -y, pixel (0, 0) at
        # (-6.3, 0, 0) mm: pyigtl's origin is the first voxel's centre.
        check(f"v{version} IMAGE spacing and axes", np.allclose(m[:3, 0], [0.2, 0, 0], atol=1e-6)
              and np.allclose(m[:3, 1], [0, -0.3, 0], atol=1e-6))
        check(f"v{version} IMAGE origin {m[:3, 3]}", np.allclose(m[:3, 3], [-6.3, 0.0, 0.0], atol=1e-4))
    check(f"v{version} TRANSFORM arrives", tf is not None)
    if tf is not None:
        want = np.array([[0, -1, 0, 10.5], [1, 0, 0, -20.25], [0, 0, 1, 30.0], [0, 0, 0, 1]])
        check(f"v{version} TRANSFORM matrix", np.allclose(tf.matrix, want, atol=1e-4))
    check(f"v{version} STRING", st is not None and st.string == "12.5 30.25")

# 2. pyigtl sends, sonoservo reads.
port = free_port()
server = pyigtl.OpenIGTLinkServer(port=port, local_server=True)
proc = subprocess.Popen([peer, "recv", f"127.0.0.1:{port}", "3"], stdout=subprocess.PIPE, text=True)
deadline = time.time() + 10
while not server.is_connected() and time.time() < deadline:
    time.sleep(0.05)
pixels = (np.arange(ROWS * COLS) % 251).astype(np.uint8).reshape(1, ROWS, COLS)
ijk = np.array([[0.25, 0, 0, -8.0], [0, -0.5, 0, -1.0], [0, 0, 1.0, 0.0], [0, 0, 0, 1]])
image = pyigtl.ImageMessage(pixels, ijk_to_world_matrix=ijk, device_name="Image")
image.header_version = 2  # pyigtl writes version 1 unless told
image.metadata = {"Probe": "L11-5v"}
matrix = np.array([[0.0, -1.0, 0.0, 10.5], [1.0, 0.0, 0.0, -20.25], [0.0, 0.0, 1.0, 30.0], [0, 0, 0, 1]])
server.send_message(image, wait=True)
transform = pyigtl.TransformMessage(matrix, device_name="ProbeToBase")
transform.header_version = 2
server.send_message(transform, wait=True)
server.send_message(pyigtl.StringMessage("probe on tissue", device_name="Text"), wait=True)
out, _ = proc.communicate(timeout=30)
server.stop()
lines = out.splitlines()
print("\n".join("live: sonoservo read: " + line for line in lines))
check("sonoservo read 3 messages", proc.returncode == 0 and len(lines) == 3)
if len(lines) == 3:
    f = lines[0].split()
    # Column i at x = -8 + 0.25 i mm, row j at y = -1 - 0.5 j mm: eq. 1's
    # sx = 0.25 mm, ixc = 32, sy = -0.5 mm, iyc = -2.
    check("IMAGE header v2 and size", f[:4] == ["IMAGE", "Image", "v2", "size"] and f[4] == f"{COLS}x{ROWS}x1")
    check("IMAGE mapping", abs(float(f[6]) - 2.5e-4) < 1e-9 and abs(float(f[8]) + 5e-4) < 1e-9
          and abs(float(f[10]) - 32.0) < 1e-3 and abs(float(f[12]) + 2.0) < 1e-3)
    check("IMAGE pixels", int(f[14]) == int(pixels.astype(int).sum()))
    check("IMAGE metadata", f[-1] == "Probe=L11-5v")
    t = lines[1].split()
    vals = [float(x) for x in t[3:]]
    want = [0, 1, 0, -1, 0, 0, 0, 0, 1, 10.5, -20.25, 30.0]
    check("TRANSFORM v2", t[:3] == ["TRANSFORM", "ProbeToBase", "v2"] and np.allclose(vals, want, atol=1e-4))
    check("STRING", lines[2].endswith("probe on tissue"))
if failures:
    sys.exit(f"live: {len(failures)} checks failed")
print("live: every check passed")
