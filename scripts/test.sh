#!/usr/bin/env bash
# The test command: set-up, formatting, lints, and every test of the workspace.
# Tests build with the `ci` profile (Cargo.toml): release code, so renders inside tests
# are quick, without the cross-crate LTO that would relink the whole program into each
# of the 66 test binaries. Its binaries are in target/ci/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "== cargo fmt --check" >&2
cargo fmt --all -- --check
echo "== cargo clippy" >&2
cargo clippy --profile ci --workspace --all-targets --locked -- -D warnings
echo "== cargo test" >&2
cargo test --profile ci --workspace --locked
# Every fuzz target for 30 s (src/bin/grsh-fuzz.rs): a crash, an abort or a reader that
# returns what it promises never to return fails the run, with the input in fuzz/crashes/.
bash scripts/fuzz.sh 30
