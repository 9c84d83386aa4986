#!/usr/bin/env bash
# Run one of the paper's benchmarks and regenerate its figures and tables.
#
#   scripts/benchmark.sh <couette|two_blocks|flow_regimes|asperities>
#                        [--backend builtin|openfoam] [--resolution coarse|medium|fine|all]
#                        [--figures-only]
#
# Runs go to runs/benchmarks/<benchmark>/<backend>_<resolution>[/<regime>]/
# (run.mcap, steps.csv, VTU series, logs, wall_seconds.txt); figures and
# tables (PNG, .md, .csv) to docs/figures/<benchmark>/ (builtin, medium) or
# docs/figures/<benchmark>/<backend>_<resolution>/ otherwise. The default
# resolution is medium (production), except for asperities, whose default
# `all` runs coarse, medium and fine for the convergence study.
# --figures-only redraws from existing runs. CARGO_TARGET_DIR is honoured;
# TFSI_BIN=DIR uses the binaries in DIR instead of building.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh

usage() { sed -n 2,15p "$0" >&2; exit 2; }
[ $# -ge 1 ] || usage
bench=$1; shift
backend=builtin; resolution=; figures_only=0
while [ $# -gt 0 ]; do
    case $1 in
        --backend) backend=${2:?--backend needs builtin or openfoam}; shift 2 ;;
        --resolution) resolution=${2:?--resolution needs coarse, medium, fine or all}; shift 2 ;;
        --figures-only) figures_only=1; shift ;;
        *) echo "benchmark.sh: unknown argument \`$1\`" >&2; usage ;;
    esac
done
case $bench in couette|two_blocks|flow_regimes|asperities) ;; *) echo "benchmark.sh: unknown benchmark \`$bench\`" >&2; usage ;; esac
case $backend in builtin|openfoam) ;; *) echo "benchmark.sh: --backend must be builtin or openfoam" >&2; exit 2 ;; esac
if [ -z "$resolution" ]; then
    if [ "$bench" = asperities ]; then resolution=all; else resolution=medium; fi
fi
case $resolution in coarse|medium|fine|all) ;; *) echo "benchmark.sh: --resolution must be coarse, medium, fine or all" >&2; exit 2 ;; esac
if [ "$resolution" = all ]; then resolutions="coarse medium fine"; else resolutions=$resolution; fi

# The case files of a benchmark (one per regime for flow_regimes).
case_files() {
    local dir=cases/$1 suffix=
    [ "$backend" = openfoam ] && suffix=_openfoam
    case $1 in
        flow_regimes) for r in slow moderate fast; do echo "$r:$dir/tfsi${suffix:+$suffix}_$r.toml"; done ;;
        *) echo "-:$dir/tfsi$suffix.toml" ;;
    esac
}

variant_flags() { case $1 in couette|two_blocks|asperities) echo --keep-dt ;; esac; }

run_one() { # case_file run_dir resolution
    local case=$1 dir=$2 res=$3
    if [ ! -f "$case" ]; then
        echo "benchmark.sh: $case does not exist: the $backend backend of $bench is pending (docs/benchmarks/$bench.md)" >&2
        exit 1
    fi
    mkdir -p "$dir"
    python3 scripts/figures/variant.py "$case" "$res" "$dir.toml" $(variant_flags "$bench")
    "$bin/coordinator" check "$dir.toml" >/dev/null
    echo "benchmark.sh: running $case ($res) -> $dir" >&2
    local start end
    start=$(date +%s.%N)
    "$bin/coordinator" up --quiet --output "$dir" "$dir.toml"
    end=$(date +%s.%N)
    python3 -c "print(f'{$end - $start:.1f}')" > "$dir/wall_seconds.txt"
}

setup_plotting
if [ $figures_only = 0 ]; then
    if [ -n "${TFSI_BIN:-}" ]; then
        bin=$TFSI_BIN
    else
        setup_rust
        cargo build --release --workspace --bins
        bin=${CARGO_TARGET_DIR:-target}/release
    fi
    for res in $resolutions; do
        for entry in $(case_files "$bench"); do
            regime=${entry%%:*}; case=${entry#*:}
            dir=runs/benchmarks/$bench/${backend}_$res
            [ "$regime" != - ] && dir=$dir/$regime
            run_one "$case" "$dir" "$res"
        done
    done
fi

runs=runs/benchmarks/$bench
figures() { # resolution -> output dir
    local out=docs/figures/$bench
    [ "$backend" != builtin ] || [ "$1" != medium ] && out=$out/${backend}_$1
    mkdir -p "$out"; echo "$out"
}
case $bench in
    couette|two_blocks)
        for res in $resolutions; do
            python3 scripts/figures/$bench.py "$runs/${backend}_$res" "$(figures "$res")"
        done ;;
    flow_regimes)
        for res in $resolutions; do
            d=$runs/${backend}_$res
            python3 scripts/figures/flow_regimes.py "$(figures "$res")" "$d/slow" "$d/moderate" "$d/fast"
        done ;;
    asperities)
        out=docs/figures/asperities
        [ "$backend" != builtin ] && out=$out/$backend
        mkdir -p "$out"
        args=()
        for res in coarse medium fine; do
            [ -f "$runs/${backend}_$res/fluid.pvd" ] && args+=("$res=$runs/${backend}_$res")
        done
        python3 scripts/figures/asperities.py "$out" "${args[@]}" ;;
esac
echo "benchmark.sh: figures and tables in docs/figures/$bench/" >&2
