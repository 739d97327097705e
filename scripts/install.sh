#!/usr/bin/env bash
# Installs grsh for every user of the machine: `bash scripts/install.sh [PREFIX]`
# (default /usr/local). The binary goes to PREFIX/bin/grsh and the Embree and TBB
# libraries it was linked with to PREFIX/lib/grsh/, where the binary's rpath
# ($ORIGIN/../lib/grsh, see build.rs) finds them before the build's own cache folder. So
# the installed grsh runs without the building user's home folder (~/.cache/grsh), for any
# user, and the PREFIX can be copied to a cluster's shared file system as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
prefix="${1:-/usr/local}"
# GRSH_BINARY installs a binary built already (the install test passes its own).
binary="${GRSH_BINARY:-target/release/grsh}"
if [ -z "${GRSH_BINARY:-}" ]; then
    cargo build --release --locked --bin grsh
fi
install -d "$prefix/bin" "$prefix/lib/grsh"
install -m 755 "$binary" "$prefix/bin/grsh"
# The libraries the binary resolves now, except the system's own (which every user has).
copied=0
while read -r lib; do
    case "$lib" in
        /usr/* | /lib/* | /lib64/*) continue ;;
    esac
    install -m 644 "$(readlink -f "$lib")" "$prefix/lib/grsh/$(basename "$lib")"
    copied=$((copied + 1))
done < <(ldd "$binary" | awk '/libembree4|libtbb/ && $3 ~ /^\// {print $3}')
chmod 755 "$prefix/lib/grsh"
echo "installed $prefix/bin/grsh and $copied libraries in $prefix/lib/grsh" >&2
