"""Where a run's coupling sweeps go, per time step, from its run.mcap.

    python3 -m pip install mcap numpy      # once
    python3 scripts/analysis/sweep_phases.py RUN_DIR [RUN_DIR ...]

Each step's sweeps fall into two phases: a plateau in which IQN-ILS
collects columns while the velocity's relative residual stays near 1,
and a geometric tail in which the temperature's residual falls to the
tolerance. The plateau ends at the first sweep with the velocity's
relative residual below 0.5; the tail's contraction per sweep is
(T_last / T_at_plateau_end)^(1 / sweeps after it). Reads the JSON
`/tfsi/iteration` channel (docs/benchmarks/asperities.md, OpenFOAM
backend, session 8).
"""
import json
import sys

import numpy as np
from mcap.reader import make_reader


def iteration_residuals(data):
    """(step, {field: relative residual}) of one `/tfsi/iteration` message."""
    d = json.loads(data)
    return d["step"], {r["field"]: r["relative"] for r in d["residuals"]}


def histories(run):
    """{step: [{field: relative residual}, ...]} in sweep order."""
    hist = {}
    with open(f"{run}/run.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/tfsi/iteration"]):
            step, residuals = iteration_residuals(message.data)
            hist.setdefault(step, []).append(residuals)
    return hist


def plateau_end(velocity):
    """The first sweep whose velocity relative residual is below 0.5 (the
    number of sweeps if none is)."""
    u = np.asarray(velocity)
    return int(np.argmax(u < 0.5)) if (u < 0.5).any() else len(u)


def main(runs):
    for run in runs:
        plateau, rate, sweeps = [], [], []
        for _, h in sorted(histories(run).items()):
            u = np.array([x["velocity"] for x in h])
            t = np.array([x["temperature"] for x in h])
            k = plateau_end(u)
            plateau.append(k)
            sweeps.append(len(h))
            if len(h) - k >= 3:
                rate.append((t[-1] / t[k]) ** (1.0 / (len(h) - 1 - k)))
        plateau, rate, sweeps = map(np.array, (plateau, rate, sweeps))
        print(f"{run}: {len(sweeps)} steps, {sweeps.mean():.1f} sweeps per step; plateau "
              f"{plateau.mean():.1f} ({plateau.min()}-{plateau.max()}); tail contraction "
              f"{np.median(rate):.2f} median ({rate.min():.2f}-{rate.max():.2f})")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(sys.argv[1:])
