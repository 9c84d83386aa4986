#!/usr/bin/env bash
# Benchmark 4's rocks on the unfitted (cut) fluid grids with the interface
# heat exchange (`[fluid.overlap] heat_exchange = "interface"`), at the three
# levels of scripts/benchmark.sh asperities (dt 0.1 s, to 4 s), and the
# rock state at 1-4 s (scripts/analysis/rock_state.py) for
# docs/benchmarks/heat_exchange.md. A level that stops (the built-in
# fluid's water at a rock-wall corner runs away on the coarse and medium
# grids) is reported with its error and the times it reached.
#
#   scripts/analysis/heat_exchange_study.sh OUT_DIR [BIN_DIR]
#
# BIN_DIR holds coordinator, tfsi-solid, tfsi-fluid (default target/release).
set -uo pipefail
cd "$(dirname "$0")/../.."
out=${1:?usage: heat_exchange_study.sh OUT_DIR [BIN_DIR]}
bin=${2:-target/release}
mkdir -p "$out"
for res in coarse medium fine; do
    python3 scripts/figures/variant.py cases/asperities/tfsi.toml "$res" "$out/$res.toml" --keep-dt
    python3 - "$out/$res.toml" <<'PY'
import sys
p = sys.argv[1]
s = open(p).read()
s = s.replace("[fluid.material]", '[fluid.overlap]\nheat_exchange = "interface"\n\n[fluid.material]', 1)
open(p, "w").write(s)
PY
    start=$(date +%s)
    "$bin/coordinator" up --quiet --output "$out/$res" "$out/$res.toml" > "$out/$res.log" 2>&1
    status=$?
    echo "$res: exit $status after $(( $(date +%s) - start )) s; $(tail -n 1 "$out/$res.log")" >> "$out/summary.txt"
    python3 scripts/analysis/rock_state.py "$out/$res" 1 2 3 4 > "$out/$res.md" 2>&1
done
cat "$out/summary.txt"
