# Sourced by the pyigtl checks (live.sh, recording.sh) from the
# repository's top: sets $venv to a virtual environment under the target
# directory holding tools/igtl/requirements.txt, installed when missing.
target="${CARGO_TARGET_DIR:-target}"
venv="$target/igtl-venv"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import pyigtl, PIL" 2>/dev/null; then
  echo "igtl: installing tools/igtl/requirements.txt into $venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r tools/igtl/requirements.txt
fi
