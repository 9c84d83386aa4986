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
# docs/figures/<benchmark>/<backend>_<resolution>/ otherwise; when both
# backends have run at a resolution, both on the same axes in
# docs/figures/<benchmark>/backends_<resolution>/ (and for flow_regimes the
# levels run of a backend in <backend>_resolutions/). The default
# resolution is medium (production), except for asperities, whose default
# `all` runs coarse, medium and fine for the convergence study.
# --figures-only redraws from existing runs. CARGO_TARGET_DIR is honoured;
# TFSI_BIN=DIR uses the binaries in DIR instead of building.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh

usage() { sed -n 2,18p "$0" >&2; exit 2; }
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

# flow_regimes on OpenFOAM: a row of cell centres on each asperity top
# (y = 0.3 and 0.7 mm, where the penalised cells are half covered) keeps the
# gap 0.4 mm wide; with the tops on cell faces the water rests half a cell
# inside the rock and the gap peak is first-order low (2.23x the inlet's at
# NY = 20 instead of 2.5x; docs/benchmarks/flow_regimes.md). That needs NY
# an odd multiple of 5, which variant.py's scaling of NY = 25 (13, 49) is
# not: the levels are set here (h = 0.067, 0.04, 0.022 mm). The fine one
# (321 x 45) needs the template's three pressure correctors (931e2ae; with
# two its step diverged into a corner flow: docs/benchmarks/flow_regimes.md,
# resolution study).
foam_rows_on_tops() { case $1 in coarse) echo 15 ;; medium) echo 25 ;; fine) echo 45 ;; esac; }

run_one() { # case_file run_dir resolution
    local case=$1 dir=$2 res=$3
    if [ ! -f "$case" ]; then
        echo "benchmark.sh: $case does not exist: the $backend backend of $bench is pending (docs/benchmarks/$bench.md)" >&2
        exit 1
    fi
    mkdir -p "$dir"
    python3 scripts/figures/variant.py "$case" "$res" "$dir.toml" $(variant_flags "$bench")
    if [ "$bench" = flow_regimes ] && [ "$backend" = openfoam ]; then
        sed -i "s/^NY = [0-9]*/NY = $(foam_rows_on_tops "$res")/" "$dir.toml"
    fi
    "$bin/coordinator" check "$dir.toml" >/dev/null
    echo "benchmark.sh: running $case ($res) -> $dir" >&2
    local start end
    start=$(date +%s.%N)
    "$bin/coordinator" up --quiet --output "$dir" "$dir.toml"
    end=$(date +%s.%N)
    python3 -c "print(f'{$end - $start:.1f}')" > "$dir/wall_seconds.txt"
    # An OpenFOAM fluid that writes no fluid.pvd itself: the record holds its
    # cell fields at every accepted step; export them and point fluid.pvd there.
    if [ ! -f "$dir/fluid.pvd" ] && [ -f "$dir/run.mcap" ]; then
        "$bin/coordinator" replay "$dir/run.mcap" --export "$dir/export" >"$dir/logs/export.log" 2>&1
        sed 's|file="fluid/|file="export/fluid/|' "$dir/export/fluid.pvd" > "$dir/fluid.pvd"
    fi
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
# Both backends on the same axes when the other one's run at this resolution
# exists (docs/figures/<benchmark>/backends_<resolution>/).
compare_backends() { # resolution -> the builtin and openfoam run (set) dirs, or nothing
    local res=$1 marker=$2
    [ -e "$runs/builtin_$res/$marker" ] && [ -e "$runs/openfoam_$res/$marker" ] || return 0
    local out=docs/figures/$bench/backends_$res
    mkdir -p "$out"
    echo "$out $runs/builtin_$res $runs/openfoam_$res"
}
case $bench in
    couette|two_blocks)
        for res in $resolutions; do
            python3 scripts/figures/$bench.py "$runs/${backend}_$res" "$(figures "$res")"
            set -- $(compare_backends "$res" fluid.pvd)
            [ $# = 0 ] || python3 scripts/figures/$bench.py --compare "$@"
        done ;;
    flow_regimes)
        for res in $resolutions; do
            d=$runs/${backend}_$res
            python3 scripts/figures/flow_regimes.py "$(figures "$res")" "$d/slow" "$d/moderate" "$d/fast"
            set -- $(compare_backends "$res" fast/fluid.pvd)
            [ $# = 0 ] || python3 scripts/figures/flow_regimes.py --compare "$@"
        done
        # The resolution study of this backend, over the levels that exist
        # (a level with some of the regimes run counts; the others are left out).
        sets=()
        for res in coarse medium fine; do
            for regime in slow moderate fast; do
                [ -f "$runs/${backend}_$res/$regime/fluid.pvd" ] && { sets+=("$runs/${backend}_$res"); break; }
            done
        done
        if [ ${#sets[@]} -ge 2 ]; then
            out=docs/figures/$bench/${backend}_resolutions
            mkdir -p "$out"
            python3 scripts/figures/flow_regimes.py --compare "$out" "${sets[@]}"
        fi ;;
    asperities)
        out=docs/figures/asperities
        [ "$backend" != builtin ] && out=$out/$backend
        mkdir -p "$out"
        # The rocks alone with the hand estimate's boundary data (no fluid,
        # all three rock levels in about a second; docs/benchmarks/asperities.md).
        if [ "$backend" = builtin ]; then
            [ $figures_only = 0 ] && TFSI_SOLID=$bin/tfsi-solid \
                python3 scripts/analysis/rock_alone.py --run "$runs/rock_alone" >/dev/null
            [ -f "$runs/rock_alone/fine/solid.pvd" ] && python3 scripts/analysis/rock_alone.py \
                "$runs"/rock_alone/{coarse,medium,fine} > "$out/rock_alone.md"
        fi
        # The 1D problem behind the hand estimate, coupled, with the water's
        # layer resolved (cases/rock_face, seconds): both heat_storage settings.
        face_case=cases/rock_face/tfsi.toml
        [ "$backend" = openfoam ] && face_case=cases/rock_face/tfsi_openfoam.toml
        if [ $figures_only = 0 ]; then
            for storage in false true; do
                mkdir -p "$runs/${backend}_rock_face_$storage"
                # Storing, the covered fluid starts at the rock's temperature
                # (cases/rock_face/tfsi.toml, [fluid.initial]).
                sed -e "s/heat_storage = false/heat_storage = $storage/" \
                    -e "/^heat_storage = true/,\$ s/^temperature = 323.0$/temperature = \"323 + 25 * (1 + signum(0.02 - y))\"/" \
                    "$face_case" > "$runs/${backend}_rock_face_$storage.toml"
                "$bin/coordinator" up --quiet --output "$runs/${backend}_rock_face_$storage" \
                    "$runs/${backend}_rock_face_$storage.toml"
            done
        fi
        [ -f "$runs/${backend}_rock_face_true/solid.pvd" ] && python3 scripts/analysis/rock_face.py \
            "$runs/${backend}_rock_face_false" "$runs/${backend}_rock_face_true" > "$out/rock_face.md"
        # The same face under-resolved, shifted, flowing and cut at an angle
        # (built-in; its OpenFOAM rows when OpenFOAM is there; ten minutes).
        if [ $figures_only = 0 ] && [ "$backend" = builtin ]; then
            TFSI_BIN=$bin python3 scripts/analysis/rock_face_study.py "$runs/rock_face_study" \
                > "$out/rock_face_study.md"
        fi
        # The rocks on fluid grids fitted to their faces, in still water
        # (cases/asperities/tfsi_fitted_still.toml to 1 s on 4 / 2 / 1 mm,
        # 2-6 min each; OpenFOAM 10-40 s) and in the flow (tfsi_fitted.toml
        # to 4 s on 4 / 2 mm, 8 / 20 min, the built-in's 1 mm stops in step
        # 6, the page; OpenFOAM 1 / 2 min, and 1 mm too). The *_openfoam.toml
        # cases on OpenFOAM (solid_dilatation). 4 and 2 mm are committed,
        # 1 mm is meshed when gmsh is there.
        fitted_suffix=; fitted_prefix=
        [ "$backend" = openfoam ] && { fitted_suffix=_openfoam; fitted_prefix=openfoam_; }
        fitted_grid() {  # prints the h mm grid's path, or nothing
            local msh=cases/asperities/channel_fitted_${1}mm.msh
            if [ ! -f "$msh" ]; then
                msh=$runs/channel_fitted_${1}mm.msh
                if [ ! -f "$msh" ] && [ $figures_only = 0 ]; then
                    if command -v gmsh >/dev/null; then
                        gmsh -2 -format msh41 -setnumber hface 0.00$1 \
                            cases/asperities/channel_fitted.geo -o "$msh" >/dev/null
                    else
                        echo "benchmark.sh: no gmsh, so no $1 mm fitted grid (pip install gmsh)" >&2
                        return
                    fi
                fi
            fi
            realpath "$msh"
        }
        # fitted_run CASE H END DIR: the case on the H mm grid to END.
        fitted_run() {
            local msh
            msh=$(fitted_grid "$2")
            [ -n "$msh" ] || return 0
            sed -e "s|^end_time = 4.0|end_time = $3|" \
                -e "s|file = \"channel_fitted_2mm.msh\"|file = \"$msh\"|" \
                -e "s|file = \"asperities_fine.msh\"|file = \"$(realpath cases/asperities/asperities_fine.msh)\"|" \
                "cases/asperities/$1" > "$4.toml"
            "$bin/coordinator" up --quiet --output "$4" "$4.toml"
        }
        for kind in still flow; do
            fitted=()
            for h in 4 2 1; do
                d=$runs/${fitted_prefix}fitted_${kind}_${h}mm
                if [ $figures_only = 0 ]; then
                    if [ $kind = still ]; then
                        fitted_run tfsi_fitted_still$fitted_suffix.toml $h 1.0 "$d"
                    elif [ $h != 1 ] || [ "$backend" = openfoam ]; then
                        fitted_run tfsi_fitted$fitted_suffix.toml $h 4.0 "$d"
                    fi
                fi
                [ -f "$d/solid.pvd" ] && fitted+=("$d")
            done
            [ ${#fitted[@]} -gt 0 ] || continue
            {
                if [ $kind = still ]; then
                    echo "# Benchmark 4's rocks in still water on fitted fluid grids"
                    echo
                    echo "cases/asperities/tfsi_fitted_still$fitted_suffix.toml to 1 s; written by scripts/benchmark.sh asperities${fitted_suffix:+ --backend openfoam} (rock_state.py, rock_alone.py)."
                else
                    echo "# Benchmark 4's rocks in the flow on fitted fluid grids"
                    echo
                    echo "cases/asperities/tfsi_fitted$fitted_suffix.toml to 4 s; written by scripts/benchmark.sh asperities${fitted_suffix:+ --backend openfoam} (rock_state.py)."
                fi
                for d in "${fitted[@]}"; do
                    echo; echo "## $(basename "$d")"; echo
                    if [ $kind = still ]; then
                        python3 scripts/analysis/rock_state.py "$d" 0.5 1
                        python3 scripts/analysis/rock_alone.py --tables-only "$d"
                    else
                        python3 scripts/analysis/rock_state.py "$d" 0.5 1 2 3 4
                    fi
                done
            } > "$out/fitted_$kind.md"
        done
        args=()
        for res in coarse medium fine; do
            [ -f "$runs/${backend}_$res/fluid.pvd" ] && args+=("$res=$runs/${backend}_$res")
        done
        python3 scripts/figures/asperities.py "$out" "${args[@]}" ;;
esac
echo "benchmark.sh: figures and tables in docs/figures/$bench/" >&2
