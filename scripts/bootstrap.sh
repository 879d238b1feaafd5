#!/usr/bin/env bash
# Create the virtual environment (.venv) if it is missing and install fenics-fibers[wheel,render,test].
#
# - finds Python >= 3.12 by running each candidate (python3.13, python3.12, python3 and
#   pyenv's versions folder: pyenv shims exist but fail for versions not selected);
# - installs the Debian/Ubuntu system libraries when they are missing (as root), or
#   prints the exact apt command and stops (as another user);
# - pip install -e .[wheel,render,test]; re-runs only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
STAMP="$VENV/.fenics-fibers-installed"

find_python() {
  local candidates=(python3.14 python3.13 python3.12 python3)
  local root=""
  if command -v pyenv >/dev/null 2>&1; then root=$(pyenv root 2>/dev/null || true); fi
  [ -z "$root" ] && [ -d "$HOME/.pyenv" ] && root="$HOME/.pyenv"
  if [ -n "$root" ] && [ -d "$root/versions" ]; then
    for v in $(ls -d "$root"/versions/3.* 2>/dev/null | sort -rV); do candidates+=("$v/bin/python"); done
  fi
  for c in "${candidates[@]}"; do
    if "$c" -c 'import sys; assert sys.version_info >= (3, 12)' >/dev/null 2>&1; then
      command -v "$c" 2>/dev/null || echo "$c"; return 0
    fi
  done
  return 1
}

system_packages() {
  # gmsh: GL/GLU/X libraries; pyvista/VTK off-screen: EGL + Mesa; FFCx JIT: a C compiler
  local pkgs=(libgl1 libglu1-mesa libxcursor1 libxft2 libxinerama1 libgomp1 libegl1 libgl1-mesa-dri
              gcc libc6-dev)
  local py="$1"
  if ! "$py" -c 'import sysconfig, os, sys; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' 2>/dev/null; then
    pkgs+=(python3-dev)
  fi
  if ! "$py" -c 'import ensurepip' >/dev/null 2>&1; then pkgs+=(python3-venv); fi
  command -v dpkg >/dev/null 2>&1 || { echo "${pkgs[@]}"; return; }
  local missing=()
  for p in "${pkgs[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
  done
  echo "${missing[@]:-}"
}

if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$(sha256sum pyproject.toml | cut -d' ' -f1)" ] \
   && "$VENV/bin/python" -c 'import fenics_fibers' >/dev/null 2>&1; then
  exit 0
fi

PY=$(find_python) || { echo "error: no Python >= 3.12 found (tried python3.14..python3, pyenv versions)." >&2
  echo "       On Debian 12 install one with pyenv; Debian 13 / Ubuntu 24.04 ship it as python3." >&2; exit 1; }
echo "Using $PY ($("$PY" --version 2>&1))"

missing=$(system_packages "$PY")
if [ -n "${missing// /}" ]; then
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "warning: not a Debian/Ubuntu system; make sure these libraries exist: $missing" >&2
  elif [ "$(id -u)" = 0 ]; then
    echo "Installing system packages: $missing"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing
  else
    echo "error: missing system packages. Run this, then try again:" >&2
    echo "  sudo apt-get update && sudo apt-get install -y --no-install-recommends $missing" >&2
    exit 1
  fi
fi

[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --upgrade pip >/dev/null 2>&1 || true
"$VENV/bin/python" -m pip install -q -e ".[wheel,render,test]"
sha256sum pyproject.toml | cut -d' ' -f1 > "$STAMP"
echo "Environment ready: $VENV"
