#!/usr/bin/env bash
# Install Modular Designer on a fresh Debian/Ubuntu machine, into a virtual environment .venv
# in the repository, with Python 3.11 (the system Python of Debian 12 is "externally managed":
# pip refuses to install into it; python3-venv comes from apt when venv/ensurepip is missing).
#
#   bash scripts/install.sh          the developer install: the package editable, with its test
#                                    extras (pinocchio, mujoco, playwright, ...), and Debian's
#                                    chromium for the real-browser test (never a downloaded browser)
#   bash scripts/install.sh --user   the designer only: the package and what it needs to run
#                                    (no test tools, no chromium): about 1 GB instead of 1.5
#
# Each step says what it does and how long it took; pip shows what it fetches and installs.
# Run it again at any time: it reuses a working .venv.
# PYTHON=/path/to/python3.11 picks the interpreter (default: python3.11, else python3).
set -euo pipefail
cd "$(dirname "$0")/.."

MODE=developer
for arg in "$@"; do
  case "$arg" in
    --user) MODE=user ;;
    --developer) MODE=developer ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "error: unknown option $arg (use --user for the designer only, or nothing for the developer install)" >&2; exit 2 ;;
  esac
done
STEPS=4
if [ "$MODE" = developer ]; then STEPS=5; fi
START=$SECONDS
STEP=0
step() {  # step "what": a numbered line with the time since the start
  STEP=$((STEP + 1))
  echo "[$STEP/$STEPS] $1 ($((SECONDS - START)) s so far)"
}

SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
APT_UPDATED=""
apt_install() {  # apt_install PACKAGE...
  if ! command -v apt-get >/dev/null 2>&1; then
    return 1
  fi
  if [ -z "$APT_UPDATED" ]; then
    $SUDO apt-get update -qq
    APT_UPDATED=1
  fi
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "$@" >/dev/null
}

# --- Python 3.11 -------------------------------------------------------------------
step "finding Python 3.11"
is_py311() { "$1" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' >/dev/null 2>&1; }
find_py311() {
  for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null 2>&1 && is_py311 "$candidate"; then echo "$candidate"; return; fi
  done
}
PY="${PYTHON:-$(find_py311)}"
if [ -z "$PY" ] && [ -z "${PYTHON:-}" ] && command -v apt-get >/dev/null 2>&1; then
  # A minimal Debian 12 may come without Python; its python3 is 3.11.
  echo "no Python 3.11 found; installing python3 and python3-venv with apt"
  apt_install python3 python3-venv || true
  PY="$(find_py311)"
fi
if [ -z "$PY" ] || ! is_py311 "$PY"; then
  echo "error: Modular Designer needs Python 3.11 (tried: ${PY:-python3.11, python3 ($(python3 --version 2>&1 || echo 'none'))});" >&2
  echo "       install it (Debian 12's python3 is 3.11; elsewhere e.g. pyenv) or set PYTHON=/path/to/python3.11" >&2
  exit 1
fi

# --- the virtual environment -----------------------------------------------------
step "the virtual environment .venv"
venv_ok() { [ -x .venv/bin/python ] && is_py311 .venv/bin/python && .venv/bin/python -m pip --version >/dev/null 2>&1; }
if venv_ok; then
  echo "reusing .venv ($(.venv/bin/python --version))"
else
  rm -rf .venv
  if ! "$PY" -m venv .venv >/dev/null 2>&1; then
    # Debian/Ubuntu ship venv's ensurepip in a separate package.
    rm -rf .venv
    echo "python's venv/ensurepip is missing; installing python3-venv with apt"
    if ! apt_install python3-venv; then
      echo "error: '$PY -m venv' failed and there is no apt-get here; install the venv module for $PY" >&2
      exit 1
    fi
    "$PY" -m venv .venv
  fi
  echo "made .venv with $(.venv/bin/python --version)"
fi

# --- chromium, for tests/test_browser.py -------------------------------------------
if [ "$MODE" = developer ]; then
  step "Debian's chromium, for the real-browser test"
  if command -v chromium >/dev/null 2>&1; then
    echo "  chromium is there already"
  elif ! apt_install chromium; then
    echo "note: no apt-get here; install chromium yourself for tests/test_browser.py" >&2
  fi
fi

# --- Mesa's EGL and software OpenGL, for designer instructions (offscreen pictures) -------
have_mesa_egl() {
  ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so.0' && ls /usr/lib/*-linux-gnu/dri/swrast_dri.so >/dev/null 2>&1
}
step "Mesa's EGL and software OpenGL (apt), for the pictures of designer instructions"
if have_mesa_egl; then
  echo "  Mesa's EGL is there already"
elif ! apt_install libegl1 libegl-mesa0 libgl1-mesa-dri; then
  echo "note: no apt-get here; install Mesa's EGL (libegl1, libegl-mesa0, libgl1-mesa-dri) for designer instructions" >&2
fi

# --- the designer (and, for developers, its test tools) -------------------------------
pip_install() {  # pip's own progress (what it collects, downloads, installs), without the already-satisfied lines
  .venv/bin/python -m pip install --disable-pip-version-check "$@" 2>&1 \
    | { grep --line-buffered -v '^Requirement already satisfied' || true; }
}
if [ "$MODE" = developer ]; then
  step "the designer, editable, with its test tools (pip: minutes; a .venv of about 1.5 GB)"
  pip_install -e '.[test]'
else
  step "the designer (pip: minutes; a .venv of about 1 GB)"
  pip_install .
fi
echo "installed $(.venv/bin/designer --version) into .venv in $((SECONDS - START)) s:"
echo "  .venv/bin/designer serve        start the designer (http://127.0.0.1:8080/)"
if [ "$MODE" = developer ]; then
  echo "  .venv/bin/python -m pytest      run the tests"
  echo "  (or '. .venv/bin/activate' first, then 'designer serve', 'python -m pytest')"
else
  echo "  .venv/bin/designer examples     the example designs (designer fk fig3b_ring)"
  echo "  (or '. .venv/bin/activate' first, then 'designer serve')"
fi
