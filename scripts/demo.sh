#!/usr/bin/env bash
# The demo command: set-up, a release build, and every example scene and gallery
# script rendered to out/*.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release --locked --bins
mkdir -p out
root=$PWD
for scene in examples/scenes/*.lua examples/gallery/*.lua; do
  echo "== $scene" >&2
  (cd out && "$root/target/release/grsh" --samples 4 "$root/$scene")
done
echo "== examples/face.lua --headless" >&2
(cd out && "$root/target/release/grsh" "$root/examples/face.lua" --headless)
echo "demo: images are in $root/out/" >&2
ls -1 out/*.png >&2
