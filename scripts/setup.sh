#!/usr/bin/env bash
# Idempotent set-up: GL system libraries, torch, and `pip install -e ".[dev]"`.
# A second run installs nothing and only checks (a couple of seconds).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python}"
STAMP_DIR=.make
STAMP="$STAMP_DIR/install.stamp"

# --- a. GL libraries (headless MuJoCo rendering: EGL, with OSMesa as fallback) ---
GL_PKGS=(libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6)
missing=()
for pkg in "${GL_PKGS[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$pkg")
    fi
done
if [ "${#missing[@]}" -eq 0 ]; then
    echo "gl: ok"
else
    if [ "$(id -u)" -eq 0 ]; then
        SUDO=()
    elif command -v sudo >/dev/null 2>&1; then
        SUDO=(sudo)
    else
        echo "gl: missing ${missing[*]}; not root and no sudo. Install them with:" >&2
        echo "    apt-get install -y --no-install-recommends ${missing[*]}" >&2
        exit 1
    fi
    echo "gl: installing ${missing[*]}"
    "${SUDO[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${SUDO[@]}" apt-get install -y -qq --no-install-recommends \
        "${missing[@]}" >/dev/null
    echo "gl: installed"
fi

# --- b. torch, before anything that depends on it ---
if torch_version="$("$PYTHON" -c 'import torch; print(torch.__version__)' 2>/dev/null)"; then
    echo "torch: ok ($torch_version)"
else
    echo "torch: installing torch==2.13.0"
    "$PYTHON" -m pip install -q torch==2.13.0
    torch_version="$("$PYTHON" -c 'import torch; print(torch.__version__)')"
    echo "torch: installed ($torch_version)"
fi

# --- c. the package itself, editable, with the dev extra ---
want="$(cat setup.cfg pyproject.toml | sha256sum | cut -d' ' -f1)"
have="$(cat "$STAMP" 2>/dev/null || true)"

# Checks, without importing anything (importing torchrl alone takes ~3 s), that the
# srl distribution is installed and resolves to this checkout (cwd removed from
# sys.path, so ./srl cannot fake it) and that the main dependencies are findable.
deps_ok() {
    "$PYTHON" - <<'PY' 2>/dev/null
import importlib.metadata as md
import importlib.util as iu
import os
import sys
sys.path = [p for p in sys.path if p not in ("", ".", os.getcwd())]  # ignore ./srl, ./srl.egg-info
md.version("srl")
spec = iu.find_spec("srl")  # must resolve to this checkout (editable install)
here = os.path.realpath(os.path.join(os.getcwd(), "srl"))
if spec is None or not spec.origin or os.path.dirname(os.path.realpath(spec.origin)) != here:
    sys.exit(1)
missing = [m for m in ("torchrl", "tensordict", "dm_control", "mujoco", "hydra", "sklearn", "pytest", "xdist")
           if iu.find_spec(m) is None]
sys.exit(1 if missing else 0)
PY
}

if [ ! -f srl/__init__.py ]; then
    echo "srl: FAILED: srl/__init__.py not found in $(pwd); nothing to install" >&2
    exit 1
fi

if [ "$want" = "$have" ] && deps_ok; then
    echo "srl: up to date"
else
    echo "srl: installing (pip install -e \".[dev]\")"
    rm -f "$STAMP"
    if ! "$PYTHON" -m pip install -q -e ".[dev]"; then
        echo "srl: FAILED: pip install -e \".[dev]\" did not succeed (see the pip output above)" >&2
        exit 1
    fi
    if ! deps_ok; then
        echo "srl: FAILED: installed, but srl or a dependency is still not found" >&2
        exit 1
    fi
    mkdir -p "$STAMP_DIR"
    echo "$want" > "$STAMP"
    echo "srl: installed"
fi
