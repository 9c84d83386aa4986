"""Benchmark 4's rocks alone (cases/asperities/rock_alone.toml: bases clamped
at 473 K, wetted faces held at the 349.2 K contact temperature) against the
hand estimate's 1D layers: a sudden surface temperature T_s on rock at
T_i = 373 K gives

    T(d, t)  = T_i + (T_s - T_i) erfc(d / (2 sqrt(kappa t)))     at depth d,
    sigma_t  = -E alpha (T - T_ref) / (1 - nu)                   along the surface
               (the bulk holds the layer's in-plane strain, plane strain out of it),
    lift     = (1 + nu) / (1 - nu) alpha (dT_base - dT_top) 2 sqrt(kappa t / pi)
               (the heated base layer's free vertical expansion less the
               cooled top skin's contraction; the bottom rocks' top faces).

The FE stresses are cell-centre values (solid output), so each is compared
with the hand value at its cell centre's depth, and with the hand stress of
the FE cell's own centre temperature (which separates the mechanics from the
thermal resolution). Cells are taken at mid-width of the bottom rocks
(x = 1.5 and 3.5 m): those on the top face and those on the base.

    python3 scripts/analysis/rock_alone.py RUN [RUN ...]     compare runs
    python3 scripts/analysis/rock_alone.py --tables-only RUN ...   the same
        without the page title (coupled runs: scripts/benchmark.sh)
    python3 scripts/analysis/rock_alone.py --run OUT         run the three rock
        levels with target/release/tfsi-solid into OUT/{coarse,medium,fine},
        then compare (TFSI_SOLID=path overrides the binary)

Needs meshio and numpy.
"""

import math
import os
import subprocess
import sys
import tomllib

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "figures"))
import tfsi_out as T  # noqa: E402

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
CASE = os.path.join(ROOT, "cases", "asperities", "rock_alone.toml")

# The rock as the case has it (Table 3, our expansion; stress-free at the
# initial temperature).
with open(CASE, "rb") as f:
    _MATERIAL = tomllib.load(f)["material"]
RHO, C, K = (_MATERIAL[k] for k in ("density", "specific_heat", "thermal_conductivity"))
E, NU, ALPHA = (_MATERIAL[k] for k in ("youngs_modulus", "poisson_ratio", "thermal_expansion"))
T_INITIAL, T_BASE = _MATERIAL["reference_temperature"], 473.0
# Contact temperature of rock and still water (Table 3 effusivities).
E_ROCK, E_WATER = math.sqrt(K * RHO * C), math.sqrt(0.6 * 1000.0 * 4200.0)
T_CONTACT = (E_ROCK * T_INITIAL + E_WATER * 323.0) / (E_ROCK + E_WATER)
KAPPA = K / (RHO * C)
TRAPEZOID = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 has only trapz
Y_TOPS, CENTRES = 0.25, (1.5, 3.5)


def hand_temperature(surface, depth, t):
    return T_INITIAL + (surface - T_INITIAL) * math.erfc(depth / (2.0 * math.sqrt(KAPPA * t)))


def layer_stress(temp):
    return -E * ALPHA * (temp - T_INITIAL) / (1.0 - NU)


def hand_lift(t):
    return ((1 + NU) / (1 - NU) * ALPHA * ((T_BASE - T_INITIAL) - (T_INITIAL - T_CONTACT))
            * 2.0 * math.sqrt(KAPPA * t / math.pi))


def cells(m):
    """Cell corner lists, centres, centre temperatures (the mean of a
    bilinear cell's corners) and stresses."""
    conn = np.vstack([b.data[:, :4] for b in m.cells])
    centres = m.points[conn].mean(axis=1)
    temp = np.asarray(m.point_data["temperature"])[conn].mean(axis=1)
    stress = np.vstack([np.asarray(b) for b in m.cell_data["stress"]])
    return conn, centres, temp, stress


def mid_width_cells(m, conn, centres, top):
    """The cells on the bottom rocks' top face (top=True) or on their base
    that are nearest the rocks' mid-width (x = 1.5, 3.5 m): two per rock,
    one each side of the mid-line. Returns their indices and depths."""
    y_face = Y_TOPS if top else 0.0
    on_face = (np.abs(m.points[conn][:, :, 1] - y_face) < 1e-9).any(axis=1)
    on_face &= centres[:, 1] < Y_TOPS
    depth = np.abs(centres[:, 1] - y_face)
    picked = []
    for xc in CENTRES:
        near = np.flatnonzero(on_face & (np.abs(centres[:, 0] - xc) < 0.3))
        order = near[np.argsort(np.abs(centres[near, 0] - xc))]
        picked.extend(order[:2])
    return np.array(picked), depth


def top_face_lift(m):
    """The bottom rocks' top faces' vertical motion, each over both rocks:
    the plain mean over the face nodes (rock_state.py's measure in the
    coupled tables), the mean along the faces (trapezoid rule; the nodes
    crowd towards the corners, so the two differ) and at mid-width."""
    uy = np.asarray(m.point_data["displacement"])[:, 1]
    on_top = np.abs(m.points[:, 1] - Y_TOPS) < 1e-9
    node_mean = uy[on_top].mean()
    means, mids = [], []
    for xc in CENTRES:
        nodes = np.flatnonzero(on_top & (np.abs(m.points[:, 0] - xc) < 0.3))
        nodes = nodes[np.argsort(m.points[nodes, 0])]
        x = m.points[nodes, 0]
        means.append(TRAPEZOID(uy[nodes], x) / (x[-1] - x[0]))
        mids.append(np.interp(xc, x, uy[nodes]))
    return node_mean, np.mean(means), np.mean(mids)


def report(run):
    level = os.path.basename(os.path.normpath(run))
    print(f"\n### {level} ({run})\n")
    print(f"hand: kappa {KAPPA:.4e} m^2/s, contact temperature {T_CONTACT:.2f} K, "
          f"surface stresses {layer_stress(T_CONTACT) / 1e6:.3f} MPa (top skin), "
          f"{layer_stress(T_BASE) / 1e6:.3f} MPa (base layer)\n")
    print("| t [s] | rock T min / max [K] | layer | cell depth [mm] | cell T: FE / hand [K] | "
          "sigma_xx: FE / hand at the depth / hand of the FE T [MPa] | most tensile / compressive, "
          "whole rock [MPa] | bottom tops' lift: FE node mean / face mean / mid-width; hand [um] |")
    print("|---|---|---|---|---|---|---|---|")
    for t, path in T.series(run, "solid"):
        if t <= 0.0:
            continue
        m = T.meshio.read(path)
        conn, centres, temp, stress = cells(m)
        nodal = np.asarray(m.point_data["temperature"])
        node_mean, lift, lift_mid = top_face_lift(m)
        for layer, surface, top in (("top skin", T_CONTACT, True), ("base layer", T_BASE, False)):
            row, depth = mid_width_cells(m, conn, centres, top)
            d = depth[row].mean()
            fe_t, fe_s = temp[row].mean(), stress[row, 0].mean()
            hand_t = hand_temperature(surface, d, t)
            print(f"| {t:g} | {nodal.min():.2f} / {nodal.max():.2f} | {layer} | {d * 1e3:.2f} | "
                  f"{fe_t:.2f} / {hand_t:.2f} | {fe_s / 1e6:.3f} / {layer_stress(hand_t) / 1e6:.3f} / "
                  f"{layer_stress(fe_t) / 1e6:.3f} | {stress[:, :2].max() / 1e6:.3f} / "
                  f"{stress[:, :2].min() / 1e6:.3f} | {node_mean * 1e6:.2f} / {lift * 1e6:.2f} / "
                  f"{lift_mid * 1e6:.2f}; {hand_lift(t) * 1e6:.2f} |")


def run_levels(out):
    binary = os.environ.get("TFSI_SOLID", os.path.join(ROOT, "target", "release", "tfsi-solid"))
    text = open(CASE).read()
    runs = []
    for level in ("coarse", "medium", "fine"):
        case = os.path.join(os.path.abspath(out), f"rock_alone_{level}.toml")
        mesh = os.path.abspath(os.path.join(ROOT, "cases", "asperities", f"asperities_{level}.msh"))
        os.makedirs(out, exist_ok=True)
        with open(case, "w") as f:
            f.write(text.replace('"asperities_medium.msh"', f'"{mesh}"'))
        run = os.path.join(out, level)
        subprocess.run([binary, "run", case, "--output", run], check=True,
                       stdout=subprocess.DEVNULL)
        runs.append(run)
    return runs


def main(args):
    if not args:
        raise SystemExit(__doc__)
    # --tables-only: the tables of other runs (coupled ones) without the
    # rocks-alone page's title.
    tables_only = args[0] == "--tables-only"
    runs = run_levels(args[1]) if args[0] == "--run" else args[1:] if tables_only else args
    if not tables_only:
        print("# Benchmark 4's rocks alone against the hand estimate's 1D layers\n")
        print("cases/asperities/rock_alone.toml on each rock level; written by "
              "scripts/analysis/rock_alone.py (docs/benchmarks/asperities.md, \"The rocks alone\").")
    for run in runs:
        report(run)


if __name__ == "__main__":
    main(sys.argv[1:])
