#!/usr/bin/env bash
# Makes the Python environment that tests/python/read_recording.py runs in:
# a venv with the official MCAP readers at pinned versions, so CI checks
# recordings against the same library every time.
#
#   bash tests/python/setup.sh [VENV]     (default: target/python-venv in the repo)
#
# Idempotent: with the pinned versions already there it only checks and
# prints. Progress goes to stderr; the last line on stdout is the venv's
# python. PYTHON names the interpreter to build the venv from (default
# python3).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
venv="${1:-$root/target/python-venv}"
base_python="${PYTHON:-python3}"

# Pinned together: mcap-ros2-support 0.6.0 requires mcap >= 1.6.0; lz4 and
# zstandard are mcap's chunk decompressors (maglev writes lz4 by default).
pins=(
    "mcap==1.6.0"
    "mcap-ros2-support==0.6.0"
    "lz4==4.4.5"
    "zstandard==0.26.0"
)

# Checks the pins themselves, not only that the modules import, so changing
# a pin above reinstalls.
check='
import sys
from importlib.metadata import version
import mcap.reader, mcap_ros2.decoder, lz4.frame, zstandard
for pin in sys.argv[1:]:
    name, want = pin.split("==")
    if version(name) != want:
        sys.exit(1)
'

installed() {
    [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "$check" "${pins[@]}" >/dev/null 2>&1
}

if ! installed; then
    mkdir -p "$(dirname "$venv")"
    # Two test runs may set up the same venv at once; pip in one venv from
    # two processes at a time corrupts it.
    exec 9>"$venv.lock"
    if command -v flock >/dev/null; then
        flock 9
    fi
    if ! installed; then
        if ! command -v "$base_python" >/dev/null; then
            echo "setup.sh: $base_python not found (set PYTHON to a Python 3 interpreter)" >&2
            exit 1
        fi
        if ! "$venv/bin/python" -c pass >/dev/null 2>&1; then
            echo "setup.sh: creating $venv with $base_python" >&2
            "$base_python" -m venv --clear "$venv"
        fi
        echo "setup.sh: installing ${pins[*]}" >&2
        "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-input \
            "${pins[@]}" >&2
        if ! installed; then
            echo "setup.sh: $venv still lacks ${pins[*]} after installing" >&2
            exit 1
        fi
    fi
fi

echo "$venv/bin/python"
