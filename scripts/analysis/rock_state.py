"""Benchmark 4's rocks at given times, from a coupled run's VTU output: the
rock's coldest node (and where), how many nodes lie below the water's
323 K, below 273 K and above the 473 K walls, the most tensile and most
compressive in-plane normal stress (cell values), the mean vertical motion
of the bottom rocks' top faces (y = 0.25 m; the plain node mean, and since
session 10 also the mean along the faces and the mid-width value, as
rock_alone.py), and the heat out of the rocks (steps.csv). These are the quantities of docs/benchmarks/asperities.md's
skin-grid tables. A second table gives the wetted faces' temperature
(boundary nodes off the walls) on the tops and on the slanted sides, the
faces the hand estimate puts at the 349.16 K contact temperature.

    python3 scripts/analysis/rock_state.py RUN_DIR [t ...]   (default 1 2 3 4)

Needs meshio and numpy; a time without a VTU is reported as missing. RUN_DIR
may also be a `coordinator replay --export` folder (every step's state, no
stresses) with the run's steps.csv copied into it.
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "figures"))
import tfsi_out as T  # noqa: E402
from rock_alone import top_face_lift  # noqa: E402

T_WATER, T_FREEZE, T_WALL = 323.0, 273.0, 473.0


def solid_at(run, t):
    """The solid's VTU at t, or None when the run wrote none then."""
    try:
        return T.at_time(run, "solid", t)
    except SystemExit:
        return None


def rock_row(m, t):
    temp = np.asarray(m.point_data["temperature"])
    k = int(temp.argmin())
    # `coordinator replay --export` writes no stresses.
    stress = (np.vstack([np.asarray(b) for b in m.cell_data["stress"]])[:, :2]
              if "stress" in m.cell_data else np.full((1, 2), np.nan))
    node_mean, face_mean, mid_width = top_face_lift(m)
    return {
        "t": t,
        "T_min": temp.min(),
        "where": (m.points[k, 0], m.points[k, 1]),
        "below_water": int((temp < T_WATER).sum()),
        "below_freezing": int((temp < T_FREEZE).sum()),
        "above_wall": int((temp > T_WALL).sum()),
        "nodes": len(temp),
        "tension": stress.max(),
        "compression": stress.min(),
        "tops_dy": node_mean,
        "tops_face": face_mean,
        "tops_mid": mid_width,
    }


def wetted_faces(m):
    """Temperatures of the rocks' wetted-face nodes: the boundary nodes
    (on an edge of one cell only) off the walls y = 0, 1 m, split into the
    tops (y = 0.25 or 0.8 m) and the slanted sides."""
    edges = {}
    for block in m.cells:
        corners = block.data[:, :4]
        for a, b in zip(corners.T, np.roll(corners, -1, axis=1).T):
            for e in zip(np.minimum(a, b), np.maximum(a, b)):
                edges[e] = edges.get(e, 0) + 1
    nodes = np.unique([n for e, count in edges.items() if count == 1 for n in e])
    y = m.points[nodes, 1]
    nodes = nodes[(y > 1e-9) & (y < 1.0 - 1e-9)]
    y = m.points[nodes, 1]
    temp = np.asarray(m.point_data["temperature"])[nodes]
    top = (np.abs(y - 0.25) < 1e-9) | (np.abs(y - 0.8) < 1e-9)
    return temp[top], temp[~top]


def main(run, *times):
    times = [float(t) for t in times] or [1.0, 2.0, 3.0, 4.0]
    s = T.steps(run)
    print(f"{run}: {len(s['iterations'])} steps, {s['iterations'].mean():.2f} coupling iterations "
          f"per step (max {s['iterations'].max()}), unconverged {(~s['converged']).sum()}")
    print("| t [s] | rock min T [K] (where) | nodes < 323 / < 273 / > 473 K (of all) | "
          "most tensile / compressive stress [MPa] | bottom tops' mean vertical motion [um] | "
          "heat out of the rocks [W/m] | bottom tops: face mean / mid-width [um] |")
    print("|---|---|---|---|---|---|---|")
    meshes = {t: solid_at(run, t) for t in times}
    for t in times:
        if meshes[t] is None:
            print(f"| {t:g} | missing | | | | | |")
            continue
        r = rock_row(meshes[t], t)
        i = int(np.argmin(np.abs(s["time"] - t)))
        heat = -s["heat_rate"][i] if abs(s["time"][i] - t) < 1e-6 else float("nan")
        print(f"| {t:g} | {r['T_min']:.2f} ({r['where'][0]:.3f}, {r['where'][1]:.3f} m) | "
              f"{r['below_water']} / {r['below_freezing']} / {r['above_wall']} (of {r['nodes']}) | "
              f"{r['tension'] / 1e6:.3f} / {r['compression'] / 1e6:.3f} | {r['tops_dy'] * 1e6:.2f} | "
              f"{heat:.3g} | {r['tops_face'] * 1e6:.2f} / {r['tops_mid'] * 1e6:.2f} |")
    print("\n| t [s] | tops: mean / min / max T [K] | slanted sides: mean / min / max T [K] |")
    print("|---|---|---|")
    for t in times:
        if meshes[t] is None:
            continue
        tops, sides = wetted_faces(meshes[t])
        print(f"| {t:g} | {tops.mean():.2f} / {tops.min():.2f} / {tops.max():.2f} | "
              f"{sides.mean():.2f} / {sides.min():.2f} / {sides.max():.2f} |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(*sys.argv[1:])
