#!/usr/bin/env bash
# Installs what grsh needs to build and run on a fresh Debian/Ubuntu machine, then
# nothing else. Idempotent and quick when everything is already there.
#
#   - Debian packages: a C compiler (mlua builds Lua from source), pkg-config, Python 3
#     with pip (to fetch the Embree wheel), Mesa's EGL/GL (headless OpenGL), and Xvfb
#     with xdotool and xwd (the UI's tests drive a real window on a virtual display).
#   - Embree 4: the system's when pkg-config knows `embree4` (Ubuntu 24.04, Debian
#     trixie, Homebrew, Arch), else the copy scripts/fetch-embree.sh keeps in a cache.
#   - Rust: must already be installed (https://rustup.rs); this script says so if not.
#   - Slurm and munge (slurm-wlm, munge), for the test that renders an animation on a real
#     one-node cluster (tests/slurm.rs, through scripts/slurm-one-node.sh; it fails in CI,
#     and is skipped by name elsewhere, without them); the test runs private daemons of its own.
#   - Pixar's usd-core (a ~30 MB wheel) in a virtual environment of its own under the
#     cache folder, for the test that opens the .usda files grsh writes with USD itself
#     (tests/strands_io.rs; it fails in CI, and is skipped by name elsewhere, without it).
set -euo pipefail
cd "$(dirname "$0")/.."

log() { printf 'setup: %s\n' "$*" >&2; }

need_pkgs=()
have_pkg() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'; }
for p in gcc g++ make pkg-config python3 python3-pip python3-venv ca-certificates libegl1 libegl-mesa0 libgl1-mesa-dri \
         xvfb xauth libxcursor1 libxi6 libxkbcommon-x11-0 xdotool x11-apps slurm-wlm munge; do
  have_pkg "$p" || need_pkgs+=("$p")
done
# python3-pip may be provided by a pyenv/venv Python instead of Debian's package.
if [ ${#need_pkgs[@]} -gt 0 ] && python3 -m pip --version >/dev/null 2>&1; then
  need_pkgs=("${need_pkgs[@]/python3-pip}")
fi
# Likewise python3-venv, where that Python can make virtual environments with pip.
if [ ${#need_pkgs[@]} -gt 0 ] && python3 -c 'import ensurepip, venv' >/dev/null 2>&1; then
  need_pkgs=("${need_pkgs[@]/python3-venv}")
fi
need_pkgs=($(printf '%s\n' "${need_pkgs[@]}" | grep -v '^$' || true))
if [ ${#need_pkgs[@]} -gt 0 ]; then
  if ! command -v apt-get >/dev/null; then
    log "missing packages (${need_pkgs[*]}) and no apt-get: install them with your package manager"
    exit 1
  fi
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  log "installing Debian packages: ${need_pkgs[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_pkgs[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null; then
  log "cargo was not found: install Rust with rustup (https://rustup.rs) and run this again"
  exit 1
fi

if [ -n "${EMBREE_DIR:-}" ]; then
  log "using Embree from EMBREE_DIR=$EMBREE_DIR"
elif pkg-config --atleast-version=4 embree4 2>/dev/null; then
  log "using the system's Embree $(pkg-config --modversion embree4)"
else
  bash scripts/fetch-embree.sh
fi

usd_venv="${XDG_CACHE_HOME:-$HOME/.cache}/grsh/usd-venv"
if "$usd_venv/bin/python" -c 'from pxr import Usd' >/dev/null 2>&1; then
  :
else
  log "installing Pixar's usd-core into $usd_venv (for the USD check in tests/strands_io.rs)"
  mkdir -p "$(dirname "$usd_venv")"
  if ! { python3 -m venv "$usd_venv" && "$usd_venv/bin/python" -m pip install -q usd-core; }; then
    log "could not install usd-core: tests/strands_io.rs's USD check will fail in CI and be skipped elsewhere"
  fi
fi
