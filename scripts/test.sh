#!/usr/bin/env bash
# Every test, with everything it needs installed first (fresh Debian, as root).
# Usage: scripts/test.sh   (CI runs exactly this through .ci/run)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
setup_rust
check_disk 10
setup_meshio
# Build the OpenFOAM bridge in the test profile: one profile for everything.
export TFSI_BRIDGE_PROFILE=dev
setup_openfoam
# The OpenFOAM tests fail (rather than skip) when OpenFOAM is missing.
export TFSI_REQUIRE_OPENFOAM=1
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
# The end-to-end tests run the binaries, so build them in the test profile first.
cargo build --workspace --bins
cargo test --workspace
