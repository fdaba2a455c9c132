#!/usr/bin/env python3
"""OpenIGTLink messages made by pyigtl, for sonoservo-igtl's conformance test.

    pip install -r tools/igtl/requirements.txt
    python3 tools/igtl/make_golden.py crates/igtl/tests/data

Each file is one whole message (header and body) as pyigtl packs it, with
a fixed timestamp so that the bytes are reproducible.
"""

import os
import sys

import numpy as np
import pyigtl

out = sys.argv[1]
os.makedirs(out, exist_ok=True)
stamp = 1000.5  # seconds since 1970: 1000 s and half a second


def save(name, message):
    with open(os.path.join(out, name), "wb") as f:
        f.write(message.pack())


matrix = np.array(
    [[0.0, -1.0, 0.0, 10.5], [1.0, 0.0, 0.0, -20.25], [0.0, 0.0, 1.0, 30.0], [0, 0, 0, 1]]
)
t = pyigtl.TransformMessage(matrix, timestamp=stamp, device_name="ProbeToBase")
save("transform_v1.bin", t)
t.header_version = 2
save("transform_v2.bin", t)

save("string_v1.bin", pyigtl.StringMessage("probe on tissue", timestamp=stamp, device_name="Text"))

# A 4 x 3 uint8 frame (i fastest), 0.1 mm x 0.2 mm pixels, origin (1, 2, 3) mm.
pixels = np.arange(12, dtype=np.uint8).reshape(1, 3, 4)
ijk = np.array([[0.1, 0, 0, 1.0], [0, 0.2, 0, 2.0], [0, 0, 1.0, 3.0], [0, 0, 0, 1]])
image = pyigtl.ImageMessage(pixels, ijk_to_world_matrix=ijk, timestamp=stamp, device_name="Image")
save("image_v1.bin", image)
image.header_version = 2
image.metadata = {"Probe": "L11-5v", "Depth": "60 mm"}
save("image_v2_metadata.bin", image)
