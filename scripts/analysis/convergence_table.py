"""Coupling iterations per step of the shipped cases (short runs), with two
coordinators: each case as committed, and each case with the convergence
settings left at their defaults (no `absolute_tolerance`, no
`acceleration`), the way a new user would write it.

    python3 scripts/analysis/convergence_table.py OUT_DIR --after BIN_DIR [--before BIN_DIR]
                                                  [--only NAME ...]

BIN_DIR holds `coordinator`, `tfsi-solid` and `tfsi-fluid`; `--before` is a
build of an earlier revision (the "before" columns), `--after` this one.
Every run goes to OUT_DIR/<case>/<before|after>_<as-committed|defaults>/,
the table (markdown) to OUT_DIR/convergence.md and stdout. A run that
stops (not converged, diverged) is reported as such with the step it
stopped in.
"""

import argparse
import csv
import os
import re
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# name: (case file, end time, extra substitutions (regex, replacement))
CASES = {
    "couette": ("cases/couette/tfsi.toml", None, []),
    "couette fine (8 x 40 / 16 x 16)": (
        "cases/couette/tfsi.toml",
        None,
        [(r"cells = \[8, 8\]", "cells = [16, 16]"), (r"cells = \[4, 20\]", "cells = [8, 40]")],
    ),
    "two_blocks": ("cases/two_blocks/tfsi.toml", None, []),
    "flow_regimes slow (0.1 s)": ("cases/flow_regimes/tfsi_slow.toml", 0.1, []),
    "flow_regimes fast (0.1 s)": ("cases/flow_regimes/tfsi_fast.toml", 0.1, []),
    "asperities coarse (1 s)": (
        "cases/asperities/tfsi.toml",
        1.0,
        [(r"_medium\.msh", "_coarse.msh"), (r"^dt = 0\.1", "dt = 0.2")],
    ),
    "rock_face (1 s)": ("cases/rock_face/tfsi.toml", None, []),
    "expanding block in still water (1 step)": ("cases/expanding_block/tfsi.toml", None, []),
    "hot block in a slow channel (1 s)": ("cases/hot_block/tfsi.toml", 1.0, []),
}

TUNING_KEYS = ("absolute_tolerance", "acceleration")


def with_defaults(text):
    """The [coupling] section without the keys that tune convergence."""
    out, section = [], None
    for line in text.splitlines():
        m = re.match(r"^\[([^\]]+)\]", line)
        if m:
            section = m.group(1)
        key = line.split("=")[0].strip()
        if section == "coupling" and key in TUNING_KEYS:
            continue
        out.append(line)
    return "\n".join(out) + "\n"


def variant(case, end_time, subs, defaults, run_dir):
    path = os.path.join(ROOT, case)
    case_dir = os.path.dirname(path)
    text = open(path).read()
    # Mesh files relative to the case.
    text = re.sub(
        r'file = "([^"/]+)"', lambda m: f'file = "{os.path.join(case_dir, m.group(1))}"', text
    )
    for pattern, repl in subs:
        text = re.sub(pattern, repl, text, flags=re.M)
    if end_time is not None:
        text = re.sub(r"^end_time = .*$", f"end_time = {end_time}", text, flags=re.M)
    if defaults:
        text = with_defaults(text)
    os.makedirs(run_dir, exist_ok=True)
    out = os.path.join(run_dir, "tfsi.toml")
    with open(out, "w") as f:
        f.write(text)
    return out


def run(bin_dir, config, run_dir):
    started = time.time()
    p = subprocess.run(
        [os.path.join(bin_dir, "coordinator"), "up", "--quiet", "--output", os.path.join(run_dir, "run"), config],
        capture_output=True,
        text=True,
    )
    wall = time.time() - started
    steps_csv = os.path.join(run_dir, "run", "steps.csv")
    rows = list(csv.DictReader(open(steps_csv))) if os.path.isfile(steps_csv) else []
    iterations = [int(r["iterations"]) for r in rows]
    unconverged = sum(r["converged"] != "true" for r in rows)
    last_line = (p.stderr.strip().splitlines() or [""])[-1]
    return {
        "exit": p.returncode,
        "steps": len(rows),
        "iterations": sum(iterations),
        "unconverged": unconverged,
        "wall": wall,
        "message": last_line,
    }


def cell(r):
    if not r["steps"] and r["exit"] != 0:
        return "stopped in step 1"
    per = r["iterations"] / max(r["steps"], 1)
    text = f"{per:.1f} ({r['iterations']} in {r['steps']} steps"
    if r["unconverged"]:
        text += f", {r['unconverged']} unconverged"
    text += ")"
    if r["exit"] not in (0, 3):
        text += f", stopped in step {r['steps'] + 1}"
    return text


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--after", required=True)
    ap.add_argument("--before")
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args()
    builds = [("before", a.before)] if a.before else []
    builds.append(("after", a.after))
    rows = []
    for name, (case, end_time, subs) in CASES.items():
        if a.only and not any(o in name for o in a.only):
            continue
        results = {}
        for build, bin_dir in builds:
            for settings in ("as-committed", "defaults"):
                slug = re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")
                run_dir = os.path.join(a.out, slug, f"{build}_{settings}")
                config = variant(case, end_time, subs, settings == "defaults", run_dir)
                r = run(bin_dir, config, run_dir)
                results[(build, settings)] = r
                print(f"{name} / {build} / {settings}: {cell(r)} [{r['wall']:.0f} s] {r['message'][:200]}", file=sys.stderr)
        rows.append((name, results))
    header = ["case"] + [f"{b}, {s}" for b, _ in builds for s in ("as committed", "defaults")]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, results in rows:
        cells = [cell(results[(b, s)]) for b, _ in builds for s in ("as-committed", "defaults")]
        lines.append("| " + " | ".join([name] + cells) + " |")
    table = "\n".join(lines) + "\n"
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "convergence.md"), "w") as f:
        f.write(table)
    print(table)


if __name__ == "__main__":
    main()
