#!/usr/bin/env bash
# Runs one `grsh bench` suite for an earlier revision and for the working tree, in turn,
# so that their figures come from the same machine under the same load:
#
#   bash scripts/bench-against.sh REV SUITE [BENCH ARGS...]
#   bash scripts/bench-against.sh 957e988 face --runs 3     # the frame issue 11 started from
#
# Why: a shared machine's speed drifts by a third within an hour (other tenants, clock
# changes), so a figure measured in another session, or on another machine, says little
# about a change. Rounds that alternate the two builds do.
#
# REV is exported with `git archive` into target/bench-against/<commit> (no worktree to
# clean up, the repository's state untouched) and built there with its own Cargo.lock and
# target folder; the working tree is built as `cargo build --release` builds it. Each
# binary runs in its own tree, so that suites that read ./examples read their own.
# ROUNDS (default 3) sets how many alternations; every line a round prints is prefixed by
# the build it came from.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ $# -lt 2 ]; then
  echo "usage: bash scripts/bench-against.sh REV SUITE [BENCH ARGS...]  (ROUNDS=N alternations, default 3)" >&2
  exit 2
fi
rev=$1
shift
root=$PWD
commit=$(git rev-parse --verify --quiet "$rev^{commit}") || {
  echo "bench-against: '$rev' is not a commit of this repository" >&2
  exit 2
}
rounds=${ROUNDS:-3}
case $rounds in '' | *[!0-9]* | 0)
  echo "bench-against: ROUNDS must be a whole number of at least 1, not '$rounds'" >&2
  exit 2
  ;;
esac

short=${commit:0:12}
old="$root/target/bench-against/$short"
if [ ! -x "$old/target/release/grsh" ]; then
  echo "bench-against: exporting $short into $old and building it (a few minutes the first time)" >&2
  rm -rf "$old.partial"
  mkdir -p "$old.partial"
  git archive "$commit" | tar -x -C "$old.partial"
  rm -rf "$old"
  mv "$old.partial" "$old"
  (cd "$old" && CARGO_TARGET_DIR="$old/target" cargo build --release --locked --bins)
fi
echo "bench-against: building the working tree" >&2
cargo build --release --locked --bins

for round in $(seq 1 "$rounds"); do
  echo "== round $round of $rounds (load average $(cut -d' ' -f1-3 /proc/loadavg))"
  (cd "$old" && ./target/release/grsh bench "$@") 2>&1 | sed "s/^/[$short] /"
  (cd "$root" && ./target/release/grsh bench "$@") 2>&1 | sed "s/^/[working tree] /"
done
