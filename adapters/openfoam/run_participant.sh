#!/usr/bin/env bash
# Run OpenFOAM as the fluid participant of a coupled run.
#
# Usage: adapters/openfoam/run_participant.sh <prepared_case_dir> [np]
#   The coordinator spawns this with TFSI_ZENOH_CONNECT, TFSI_RUN and
#   TFSI_PARTICIPANT set and stdout/stderr going to the run's
#   logs/fluid.log. np > 1 runs decomposePar and mpirun -np <np> ... -parallel.
# Env:  TFSI_OPENFOAM_LIB_DIR  use the adapter library in this folder (and
#                              tfsiBuoyantBoussinesqPimpleFoam in ../bin) and
#                              do not build them (default: build.sh's cache,
#                              rebuilt when older than their sources)
#       TFSI_CACHE             cache root (default ~/.cache/tfsi)
#       TFSI_OPENFOAM_SPLIT    subdomains per direction for np > 1, e.g. "(1 2 1)"
#                              (default: np slabs along x)
#       TFSI_FLUID_OUTPUT      write DIR/fluid.pvd + DIR/fluid/*.vtu (coordinator up
#                              sets it to the run directory)
set -uo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
log="$(readlink -f /proc/$$/fd/1 2>/dev/null || echo "this participant's output")"
case "$log" in /dev/*|pipe:*|socket:*) log="this participant's output" ;; esac
say() { echo "openfoam participant: $*" >&2; }
die() { echo "openfoam participant: error: $*" >&2; exit 1; }

[ $# -ge 1 ] && [ $# -le 2 ] || die "usage: run_participant.sh <prepared_case_dir> [np]"
[ -d "$1" ] || die "case folder '$1' does not exist; prepare it with adapters/openfoam/prepare_case.sh"
case_dir="$(cd "$1" && pwd)"
np="${2:-1}"
[[ "$np" =~ ^[1-9][0-9]*$ ]] || die "np must be a positive integer, got '$np'"
for f in system/controlDict system/fvSolution system/fvSchemes constant/transportProperties; do
    [ -f "$case_dir/$f" ] || die "the case $case_dir has no $f; prepare it with adapters/openfoam/prepare_case.sh"
done
for v in TFSI_ZENOH_CONNECT TFSI_RUN TFSI_PARTICIPANT; do
    [ -n "${!v:-}" ] || die "$v is not set; the coordinator sets it when it launches the fluid"
done
command -v buoyantBoussinesqPimpleFoam >/dev/null 2>&1 \
    || die "OpenFOAM is not installed (apt-get install openfoam, or adapters/openfoam/build.sh as root)"

# The solver the case names: Debian's, or ours with the overlap's volume
# source ([fluid.overlap] solid_dilatation = true).
app="$(awk '$1 == "application" { sub(/;.*/, "", $2); print $2; exit }' "$case_dir/system/controlDict")"
case "$app" in
    buoyantBoussinesqPimpleFoam) build_flags=(--if-stale) ;;
    tfsiBuoyantBoussinesqPimpleFoam) build_flags=(--if-stale --solver) ;;
    *) die "$case_dir/system/controlDict names application '$app'; this adapter runs buoyantBoussinesqPimpleFoam or tfsiBuoyantBoussinesqPimpleFoam" ;;
esac

# The adapter library (and our solver if the case needs it), rebuilt when
# older than any of their sources.
if [ -n "${TFSI_OPENFOAM_LIB_DIR:-}" ]; then
    [ -d "$TFSI_OPENFOAM_LIB_DIR" ] \
        || die "TFSI_OPENFOAM_LIB_DIR=$TFSI_OPENFOAM_LIB_DIR is not a folder (it names the folder of libtfsiFoam.so; build one with adapters/openfoam/build.sh)"
    lib_dir="$(cd "$TFSI_OPENFOAM_LIB_DIR" && pwd)"
else
    lib_dir="${TFSI_CACHE:-$HOME/.cache/tfsi}/openfoam/lib"
    "$here/build.sh" "${build_flags[@]}" >/dev/null \
        || die "adapters/openfoam/build.sh failed; its output is above in $log"
fi
[ -f "$lib_dir/libtfsiFoam.so" ] \
    || die "no adapter library $lib_dir/libtfsiFoam.so; build it with adapters/openfoam/build.sh"
solver=buoyantBoussinesqPimpleFoam
if [ "$app" = tfsiBuoyantBoussinesqPimpleFoam ]; then
    solver="$(dirname "$lib_dir")/bin/$app"
    [ -x "$solver" ] || die "no $solver (the solver of [fluid.overlap] solid_dilatation = true); build it with adapters/openfoam/build.sh"
fi

export RUST_LOG="${RUST_LOG:-info}"
# Empty: no fluid.pvd (set so that mpirun -x always finds it).
export TFSI_FLUID_OUTPUT="${TFSI_FLUID_OUTPUT:-}"
export WM_PROJECT_DIR="${WM_PROJECT_DIR:-/usr/share/openfoam}"
export LD_LIBRARY_PATH="$lib_dir${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
cd "$case_dir"

# The grid: the template's blockMesh, unless the coordinator wrote one
# from [fluid] mesh.
if [ ! -f constant/polyMesh/faces ] && [ ! -f constant/polyMesh/faces.gz ]; then
    say "blockMesh"
    blockMesh -case "$case_dir" || die "blockMesh failed in $case_dir; its output is above in $log"
fi
# Initial fields that vary in space (the asperities' overlap water starts
# at the rock's temperature, as the built-in fluid's [fluid.initial]), once
# per prepared case.
if [ -f system/setExprFieldsDict ] && [ ! -f .tfsi-fields-set ]; then
    say "setExprFields"
    setExprFields -case "$case_dir" || die "setExprFields failed in $case_dir; its output is above in $log"
    touch .tfsi-fields-set
fi

child=""
forward() { [ -n "$child" ] && kill -TERM "$child" 2>/dev/null; }
trap forward TERM INT HUP

if [ "$np" -gt 1 ]; then
    command -v mpirun >/dev/null 2>&1 || die "mpirun not found (Debian's openfoam package brings OpenMPI)"
    # Debian's OpenFOAM has no scotch: split into np slabs along x (the
    # channels' long side) unless TFSI_OPENFOAM_SPLIT says e.g. "(1 2 1)".
    split="${TFSI_OPENFOAM_SPLIT:-($np 1 1)}"
    cat > system/decomposeParDict <<EOF
FoamFile { version 2.0; format ascii; class dictionary; object decomposeParDict; }
numberOfSubdomains $np;
method simple;
simpleCoeffs { n $split; delta 0.001; }
EOF
    say "decomposePar into $np subdomains"
    decomposePar -force -case "$case_dir" || die "decomposePar failed in $case_dir; its output is above in $log"
    root_flag=()
    [ "$(id -u)" = 0 ] && root_flag=(--allow-run-as-root)
    say "mpirun -np $np $app -parallel"
    mpirun -np "$np" "${root_flag[@]}" --oversubscribe \
        -x LD_LIBRARY_PATH -x WM_PROJECT_DIR -x TFSI_ZENOH_CONNECT -x TFSI_RUN -x TFSI_PARTICIPANT \
        -x RUST_LOG -x TFSI_FLUID_OUTPUT \
        "$solver" -case "$case_dir" -parallel &
else
    say "$app in $case_dir"
    "$solver" -case "$case_dir" &
fi
child=$!
wait "$child"
status=$?
# A trapped signal interrupts wait; wait again for the real exit status.
while kill -0 "$child" 2>/dev/null; do wait "$child"; status=$?; done
if [ "$status" -ne 0 ]; then
    die "$app exited with status $status in $case_dir; its output is above in $log"
fi
if [ "$np" -gt 1 ]; then
    reconstructPar -case "$case_dir" >/dev/null 2>&1 || say "warning: reconstructPar failed in $case_dir (the processor* folders hold the results)"
fi
say "done"
