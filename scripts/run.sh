#!/usr/bin/env bash
# The main job on a fresh Debian machine (as root): build in release mode and
# run the standalone thermo-elastic example. Output: runs/heated_block/solid.pvd
# (open it in ParaView). Usage: scripts/run.sh
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
setup_rust
cargo build --release -p tfsi-solid
./target/release/tfsi-solid run cases/solid_examples/heated_block.toml
