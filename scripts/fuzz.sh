#!/usr/bin/env bash
# Fuzzes grsh's readers and its Lua API: `bash scripts/fuzz.sh [SECONDS] [TARGET...]`.
# Each target runs SECONDS (default 30) from fuzz/corpus/TARGET plus seeds the engine's
# writers make, as many targets at once as there are cores (each group of targets in a
# process of its own); findings are saved in fuzz/crashes/ and make this script fail. The
# harness is src/bin/grsh-fuzz.rs (stable Rust, no instrumentation: see its header).
# Replay one finding: target/ci/grsh-fuzz --replay fuzz/crashes/FILE TARGET
# (built with the test command's `ci` profile, which the tests have built already).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
shift || true
echo "== grsh-fuzz: ${seconds} s per target" >&2
cargo build --profile ci --locked --bin grsh-fuzz
exec target/ci/grsh-fuzz --seconds "$seconds" --jobs "$(nproc)" "$@"
