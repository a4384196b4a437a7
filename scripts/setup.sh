#!/usr/bin/env bash
# Create the project's virtual environment with exact pinned versions. Idempotent.
#   bash scripts/setup.sh [VENV]      (default .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${1:-.venv}"
PYTHON="${PYTHON:-python3}"

# open3d loads libusb-1.0 at import; a fresh Debian/Ubuntu machine lacks it.
if ! ldconfig -p 2>/dev/null | grep -q "libusb-1.0.so.0"; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing libusb-1.0-0 (needed by open3d)"
    (apt-get install -y -qq libusb-1.0-0 || { apt-get update -qq && apt-get install -y -qq libusb-1.0-0; }) >/dev/null
  else
    echo "setup: open3d needs libusb-1.0; install it, e.g. 'sudo apt-get install libusb-1.0-0'" >&2
    exit 1
  fi
fi

[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)
# torch first and pinned: an unpinned torch pulls a multi-GB CUDA build.
"${PIP[@]}" install "torch==2.13.0" 2> >(grep -v "^WARNING: Location" >&2)
"${PIP[@]}" install -c constraints.txt -e ".[dev]" 2> >(grep -v "^WARNING: Location" >&2)
echo "setup: $VENV ready ($("$VENV/bin/python" -c 'import tiebot; print("tiebot", tiebot.__version__)'))"
