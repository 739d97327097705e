#!/usr/bin/env bash
# Fuzzes grsh's readers and its Lua API: `bash scripts/fuzz.sh [SECONDS] [TARGET...]`.
# Each target runs SECONDS (default 30) from fuzz/corpus/TARGET plus seeds the engine's
# writers make; findings are saved in fuzz/crashes/ and make this script fail. The
# harness is src/bin/grsh-fuzz.rs (stable Rust, no instrumentation: see its header).
# Replay one finding: target/release/grsh-fuzz --replay fuzz/crashes/FILE TARGET
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
shift || true
echo "== grsh-fuzz: ${seconds} s per target" >&2
cargo build --release --locked --bin grsh-fuzz
exec target/release/grsh-fuzz --seconds "$seconds" "$@"
