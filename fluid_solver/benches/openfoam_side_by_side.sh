#!/usr/bin/env bash
# Time per step of OpenFOAM's buoyantBoussinesqPimpleFoam (v1912) on the
# benchmark 3.3 channel, standalone (no coupling functionObject, no penalty
# fvOption), for comparison with the built-in fluid's bench
# (tfsi-fluid-bench --plain, same channel, cells, dt and step count).
#
# Usage: fluid_solver/benches/openfoam_side_by_side.sh [steps] [NY ...]
#   steps  time steps per run (default 5); NX = 8 NY; dt = 0.01 s
# Prints one markdown table row per mesh: cells, unknowns, seconds per step
# (ExecutionTime difference between the first and the last step, so the
# start-up is excluded) and the first step's time.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
die() { echo "openfoam_side_by_side: error: $*" >&2; exit 1; }
command -v buoyantBoussinesqPimpleFoam >/dev/null || die "buoyantBoussinesqPimpleFoam not on PATH (apt-get install openfoam)"
steps="${1:-5}"; shift || true
[ "$steps" -ge 2 ] || die "steps must be at least 2, got $steps"
sizes=("$@"); [ ${#sizes[@]} -gt 0 ] || sizes=(10 20 40)
dt=0.01
# Debian's OpenFOAM finds its etc/ files through WM_PROJECT_DIR.
export WM_PROJECT_DIR="${WM_PROJECT_DIR:-/usr/share/openfoam}"
work="$(mktemp -d /tmp/tfsi-foam-bench.XXXXXX)"
[ -n "${KEEP:-}" ] || trap 'rm -rf "$work"' EXIT
echo "| cells (nx x ny) | unknowns (3 per cell + T) | s/step | first step (s) |"
echo "|---|---|---|---|"
for ny in "${sizes[@]}"; do
    nx=$((8 * ny))
    case="$work/channel_$ny"
    # Water as in the built-in bench; v0 = 500: U_LIN = 100 v0 H, U_QUAD = -100 v0.
    "$repo/adapters/openfoam/prepare_case.sh" flow_regimes "$case" "$dt" \
        "$(awk -v s="$steps" -v d="$dt" 'BEGIN { printf "%.10g", s * d }')" \
        1e-6 1000 4200 1e-3 0.6 NX="$nx" NY="$ny" U_LIN=50 U_QUAD=-50000 \
        WRITE_INTERVAL=100000 2>/dev/null
    # Standalone: drop the coupling functionObject, its library and the
    # penalty fvOption (which would wait for the coordinator's fields).
    sed -i '/^libs/d; /^functions/,$d' "$case/system/controlDict"
    rm -f "$case/system/fvOptions" "$case/constant/fvOptions"
    (cd "$case" && blockMesh > log.blockMesh 2>&1) || die "blockMesh failed, see $case/log.blockMesh"
    (cd "$case" && buoyantBoussinesqPimpleFoam > log.solver 2>&1) \
        || { tail -20 "$case/log.solver" >&2; die "solver failed for ny = $ny"; }
    awk -v nx="$nx" -v ny="$ny" -v steps="$steps" '
        /^ExecutionTime/ { t[++n] = $3 }
        END {
            if (n < 2) { print "no ExecutionTime lines" > "/dev/stderr"; exit 1 }
            printf "| %d x %d | %d | %.3f | %.3f |\n", nx, ny, 4 * nx * ny, (t[n] - t[1]) / (n - 1), t[1]
        }' "$case/log.solver"
done
