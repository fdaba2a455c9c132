#!/usr/bin/env bash
# sonoservo's OpenIGTLink link against pyigtl over TCP, both ways
# (tools/igtl/live.py), in a virtual environment with the pinned pyigtl
# (tools/igtl/requirements.txt). Run from the repository's top:
# bash tools/igtl/live.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
source tools/igtl/venv.sh
cargo build --quiet --workspace --example igtl_peer
"$venv/bin/python" tools/igtl/live.py "$target/debug/examples/igtl_peer"
