#!/usr/bin/env bash
# The main job on a fresh Debian machine (as root): build in release mode and
# run the paper's benchmark 3.2 (two blocks) coupled with the built-in fluid.
# Output: runs/two_blocks/ (run.mcap, steps.csv, solid.pvd, fluid.pvd, logs/).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
setup_rust
check_disk 4
cargo build --release --workspace --bins
bin="${CARGO_TARGET_DIR:-target}/release"   # where cargo put them
"$bin/coordinator" up cases/two_blocks/tfsi.toml
"$bin/coordinator" replay runs/two_blocks/run.mcap
