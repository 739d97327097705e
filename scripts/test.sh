#!/usr/bin/env bash
# The test command: set-up, formatting, lints, and every test of the workspace.
# Tests run in release mode so that the build is shared with `scripts/demo.sh` and
# `grsh bench`, and renders inside tests are quick.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "== cargo fmt --check" >&2
cargo fmt --all -- --check
echo "== cargo clippy" >&2
cargo clippy --release --workspace --all-targets --locked -- -D warnings
echo "== cargo test" >&2
cargo test --release --workspace --locked
# Every fuzz target for 30 s (src/bin/grsh-fuzz.rs): a crash, an abort or a reader that
# returns what it promises never to return fails the run, with the input in fuzz/crashes/.
bash scripts/fuzz.sh 30
