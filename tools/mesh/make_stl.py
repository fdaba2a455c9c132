#!/usr/bin/env python3
"""Writes the built-in lesion (crates/sim/data/lesion.obj) as binary and
ASCII STL with numpy-stl, an implementation written by others, for the
STL reader's test (tests/tests/it/stl.rs): tests/data/stl/.

    pip install -r tools/mesh/requirements.txt
    python3 tools/mesh/make_stl.py crates/sim/data/lesion.obj tests/data/stl
"""
import os
import sys

import numpy as np
from stl import mesh as stl_mesh
from stl import Mode

obj, out = sys.argv[1], sys.argv[2]
vertices, faces = [], []
for line in open(obj):
    w = line.split()
    if w and w[0] == "v":
        vertices.append([float(c) for c in w[1:4]])
    elif w and w[0] == "f":
        faces.append([int(i.split("/")[0]) - 1 for i in w[1:4]])
vertices, faces = np.array(vertices), np.array(faces)
m = stl_mesh.Mesh(np.zeros(len(faces), dtype=stl_mesh.Mesh.dtype))
m.vectors[:] = vertices[faces]
m.update_normals()
os.makedirs(out, exist_ok=True)
m.save(os.path.join(out, "lesion-binary.stl"), mode=Mode.BINARY)
m.save(os.path.join(out, "lesion-ascii.stl"), mode=Mode.ASCII)
print(f"{len(faces)} triangles, volume {m.get_mass_properties()[0]:.9e} m^3 (numpy-stl)")
