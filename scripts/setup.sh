#!/usr/bin/env bash
# Set up geomark's virtual environment: system library, venv, packages.
# Usage: scripts/setup.sh [VENV_DIR]   (idempotent; `make` calls it when needed)
set -euo pipefail
venv="${1:-.venv}"
cd "$(dirname "$0")/.."

python=${PYTHON:-python3}
if ! "$python" -c 'import sys; sys.exit(sys.version_info < (3, 10))' 2>/dev/null; then
  echo "geomark needs Python >= 3.10; found: $("$python" --version 2>&1)" >&2
  exit 1
fi

# Open3D loads libusb-1.0 at import time.
if [ "$(uname -s)" = Linux ] && ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing libusb-1.0-0 (needed by Open3D)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
  else
    echo "Open3D needs the system library libusb-1.0. Run:" >&2
    echo "  sudo apt-get install -y libusb-1.0-0" >&2
    exit 1
  fi
fi

# The browser test of the HTML view (tests/test_show3d.py) drives Debian's
# chromium (playwright only steers it: it never downloads a browser).
if [ "$(uname -s)" = Linux ] && [ ! -x /usr/bin/chromium ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing chromium (browser test of geomark's HTML view)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    echo "The browser test needs Debian's chromium. Run:" >&2
    echo "  sudo apt-get install -y chromium" >&2
    exit 1
  fi
fi

[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
pip=("$venv/bin/python" -m pip install --quiet --disable-pip-version-check)
# The CPU build of torch must be in place before anny (the synth extra) asks for
# torch, or pip pulls a multi-GB CUDA build.
if ! "$venv/bin/python" -c 'import torch' 2>/dev/null; then
  "${pip[@]}" "torch==2.13.0"
fi
"${pip[@]}" -e ".[synth,dev,notebooks,dask,export]"
