#!/usr/bin/env bash
# An OpenIGTLink recording written by pyigtl (tools/igtl/recording.py),
# registered by `sonoservo register --igtl`, against the same sweep
# registered from its PNG frames and pose CSV. Run from the repository's
# top: bash tools/igtl/recording.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
source tools/igtl/venv.sh
cargo build --quiet --workspace --bin sonoservo
sweep="$(mktemp -d)"
trap 'rm -rf "$sweep"' EXIT
"$target/debug/sonoservo" render --sweep 10 --out "$sweep"
"$venv/bin/python" tools/igtl/recording.py "$target/debug/sonoservo" "$sweep"
