#!/usr/bin/env bash
# An OpenIGTLink recording written by pyigtl (tools/igtl/recording.py),
# registered by `sonoservo register --igtl`, against the same sweep
# registered from its PNG frames and pose CSV. Run from the repository's
# top: bash tools/igtl/recording.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
target="${CARGO_TARGET_DIR:-target}"
venv="$target/igtl-venv"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import pyigtl, PIL" 2>/dev/null; then
  echo "recording: installing pyigtl and Pillow into $venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r tools/igtl/requirements.txt
fi
cargo build --quiet -p sonoservo-cli
sweep="$(mktemp -d)"
trap 'rm -rf "$sweep"' EXIT
"$target/debug/sonoservo" render --sweep 10 --out "$sweep"
"$venv/bin/python" tools/igtl/recording.py "$target/debug/sonoservo" "$sweep"
