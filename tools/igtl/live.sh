#!/usr/bin/env bash
# sonoservo's OpenIGTLink link against pyigtl over TCP, both ways
# (tools/igtl/live.py), in a virtual environment with the pinned pyigtl
# (tools/igtl/requirements.txt). Run from the repository's top:
# bash tools/igtl/live.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
target="${CARGO_TARGET_DIR:-target}"
venv="$target/igtl-venv"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import pyigtl" 2>/dev/null; then
  echo "live: installing pyigtl into $venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r tools/igtl/requirements.txt
fi
cargo build --quiet -p sonoservo-node --example igtl_peer
"$venv/bin/python" tools/igtl/live.py "$target/debug/examples/igtl_peer"
