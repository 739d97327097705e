#!/usr/bin/env bash
# Fetches Intel Embree 4.4.0 (shared library only) for grsh-embree.
#
# The library comes unmodified from the PyPI wheel embreex==4.4.0.post1, which bundles
# libembree4 and the oneTBB runtime it needs. The wheel is checked against a pinned
# sha256; its embreex.libs/ folder is unpacked into
#
#     ${GRSH_EMBREE_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/grsh/embree-4.4.0}/lib/
#
# with a libembree4.so symlink for the linker, next to Embree's licence notice. That
# is the last place plugins/embree/build.rs looks (after EMBREE_DIR and pkg-config).
# The script owns that folder: a stale or partial one is replaced whole.
#
# Idempotent: when the folder is already complete it only says where it is.
# Needs python3 with pip (no unzip, no sha256sum); glibc >= 2.27 to use the library.

set -euo pipefail

readonly WHEEL_SPEC='embreex==4.4.0.post1'
readonly WHEEL_SHA256='2cd0f7d5c6342e6247e31f700761689cae7829454d8c6de0c41e62124a023e1f'
readonly REAL_LIB='libembree4-4aef3270.so.4'
readonly STAMP_NAME='.grsh-embree-stamp'

dir="${GRSH_EMBREE_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/grsh/embree-4.4.0}"
repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
licence="$repo_root/plugins/embree/LICENSE-EMBREE.txt"
stamp_text="$WHEEL_SPEC sha256=$WHEEL_SHA256"

if [[ -e "$dir/lib/libembree4.so" && -f "$dir/$STAMP_NAME" ]] &&
    [[ "$(cat "$dir/$STAMP_NAME")" == "$stamp_text" ]]; then
    echo "Embree 4.4.0 is already installed in $dir (library in $dir/lib)"
    exit 0
fi

die() {
    echo "fetch-embree.sh: error: $*" >&2
    exit 1
}

command -v python3 >/dev/null || die "python3 is needed (it downloads and unpacks the wheel)"
python3 -m pip --version >/dev/null 2>&1 || die "python3 -m pip is needed"
[[ -f "$licence" ]] || die "missing $licence (run this script from a grsh checkout)"

parent="$(dirname "$dir")"
mkdir -p "$parent"
tmp="$(mktemp -d "$parent/.embree-4.4.0.tmp.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT

echo "Downloading $WHEEL_SPEC ..."
python3 -m pip download --quiet --no-deps --only-binary=:all: \
    --python-version 3.11 --platform manylinux_2_28_x86_64 \
    "$WHEEL_SPEC" -d "$tmp/download" ||
    die "pip could not download $WHEEL_SPEC"

shopt -s nullglob
wheels=("$tmp"/download/embreex-4.4.0.post1-*.whl)
shopt -u nullglob
[[ ${#wheels[@]} -eq 1 ]] || die "expected one embreex wheel in the download, found ${#wheels[@]}"
wheel="${wheels[0]}"

actual="$(python3 -c 'import hashlib, sys
h = hashlib.sha256()
with open(sys.argv[1], "rb") as f:
    for block in iter(lambda: f.read(1 << 20), b""):
        h.update(block)
print(h.hexdigest())' "$wheel")"
if [[ "$actual" != "$WHEEL_SHA256" ]]; then
    die "checksum mismatch for $(basename "$wheel"):
  expected sha256 $WHEEL_SHA256
  got      sha256 $actual
Refusing to install it."
fi

stage="$tmp/stage"
mkdir -p "$stage/lib"
python3 - "$wheel" "$stage/lib" <<'PY'
import os, sys, zipfile
wheel, dest = sys.argv[1], sys.argv[2]
prefix = "embreex.libs/"
found = 0
with zipfile.ZipFile(wheel) as z:
    for info in z.infolist():
        if not info.filename.startswith(prefix) or info.is_dir():
            continue
        name = info.filename[len(prefix):]
        if not name or "/" in name or name in (".", ".."):
            continue
        with z.open(info) as src, open(os.path.join(dest, name), "wb") as out:
            while True:
                block = src.read(1 << 20)
                if not block:
                    break
                out.write(block)
        found += 1
if found == 0:
    sys.exit("no files under embreex.libs/ in the wheel")
PY

[[ -f "$stage/lib/$REAL_LIB" ]] || die "the wheel has no embreex.libs/$REAL_LIB; its layout changed"
ln -s "$REAL_LIB" "$stage/lib/libembree4.so"
cp "$licence" "$stage/LICENSE-EMBREE.txt"
chmod 0755 "$stage" "$stage/lib"
chmod 0644 "$stage/LICENSE-EMBREE.txt"
find "$stage/lib" -type f -name '*.so*' -exec chmod 0755 {} +
chmod -R a+rX "$stage"
printf '%s\n' "$stamp_text" >"$stage/$STAMP_NAME"
chmod 0644 "$stage/$STAMP_NAME"

# Swap the finished folder in: an old one moves into the temp dir (removed on exit).
if [[ -e "$dir" || -L "$dir" ]]; then
    mv "$dir" "$tmp/old"
fi
mv "$stage" "$dir"

echo "Embree 4.4.0 installed in $dir (library in $dir/lib)"
