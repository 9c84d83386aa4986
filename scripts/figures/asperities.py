"""Section 4 (four fracture asperities): temperature profiles across
x = 2 m at t = 1, 2, 3, 4 s with a three-resolution (Richardson) error
estimate per value, against the conduction-only wall layer and the paper's
~420 K; snapshots; the solid's thermal stress and displacement against hand
estimates; tables.

    python3 scripts/figures/asperities.py OUT_DIR coarse=RUN medium=RUN fine=RUN

Runs are `coordinator up` directories named <backend>_<resolution>
(scripts/benchmark.sh). Where the other backend's runs exist next to them
(builtin_medium <-> openfoam_medium), both backends' profiles at x = 2 m go
side by side into profiles_x2_backends.png and backends.md/.csv.
"""

import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import tfsi_out as T

TIMES = [1.0, 2.0, 3.0, 4.0]
X_PROBE = 2.0
T_IN, T_WALL, T_ROCK = 323.0, 473.0, 373.0
RHO_F, C_F, K_F = 1000.0, 4200.0, 0.6
RHO_S, C_S, K_S, E, NU, ALPHA_S = 1200.0, 790.0, 3.2, 1e9, 0.4, 8e-6
KAPPA_F = K_F / (RHO_F * C_F)
KAPPA_S = K_S / (RHO_S * C_S)
Y_SAMPLES = [0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95]


def simpson_mean(y, v):
    """Cross-section mean of nodal values on Q2 nodes (Simpson per cell)."""
    total = 0.0
    for i in range(0, len(y) - 2, 2):
        h = y[i + 2] - y[i]
        total += h / 6 * (v[i] + 4 * v[i + 1] + v[i + 2])
    return total / (y[-1] - y[0])


def profile(mesh):
    """(y, T, faces) across x = 2 m; faces (the cell boundaries along y) only
    for cell data (the OpenFOAM fluid), whose mean is then the exact
    finite-volume integral sum(T_i dy_i) rather than Simpson's rule."""
    y, v = T.line(mesh, 0, X_PROBE, "temperature")
    faces = None
    if T.is_cell_data(mesh, "temperature"):
        faces = np.unique(np.round(mesh.points[:, 1], 12))
        if len(faces) != len(y) + 1:
            raise SystemExit(f"cell column at x = {X_PROBE} m: {len(y)} cells but {len(faces)} "
                             "distinct y of points; not a structured grid")
    return y, v, faces


def section_mean(y, v, faces):
    if faces is None:
        return simpson_mean(y, v)
    return float(np.sum(v * np.diff(faces)) / (faces[-1] - faces[0]))


def sibling(run, backend):
    """The same resolution's run of another backend: .../builtin_medium -> .../openfoam_medium."""
    head, name = os.path.split(os.path.normpath(run))
    res = name.split("_", 1)[-1]
    other = os.path.join(head, f"{backend}_{res}")
    return other if os.path.isfile(os.path.join(other, "fluid.pvd")) else None


def richardson(fc, fm, ff):
    """Observed order and error estimate of the fine value (refinement 2).
    Monotone convergence: p = log2((fc - fm)/(fm - ff)), error (fm - ff)/(2^p - 1).
    Otherwise (oscillating or stalled) the larger difference is the estimate."""
    d1, d2 = fc - fm, fm - ff
    if d1 * d2 > 0 and abs(d2) < abs(d1):
        p = math.log2(d1 / d2)
        return p, abs(d2) / (2**p - 1)
    return float("nan"), max(abs(d1), abs(d2))


def wall_layer(y, t):
    """Conduction into resting water from a wall raised to 473 K at t = 0
    (both walls, semi-infinite each): the bound the wall heating obeys."""
    from math import erfc
    return T_IN + (T_WALL - T_IN) * (np.vectorize(erfc)(y / (2 * np.sqrt(KAPPA_F * t)))
                                     + np.vectorize(erfc)((1 - y) / (2 * np.sqrt(KAPPA_F * t))))


def maybe_at_time(run, participant, t):
    try:
        return T.at_time(run, participant, t)
    except SystemExit:
        return None


def profiles(runs, order):
    """prof[(res, t)] = (y, T, faces) and, per time, the resolutions that reached it."""
    prof = {}
    for res in order:
        for t in TIMES:
            m = maybe_at_time(runs[res], "fluid", t)
            if m is not None:
                prof[(res, t)] = profile(m)
    # A run still going (or stopped) contributes the times it reached.
    have = {t: [r for r in order if (r, t) in prof] for t in TIMES}
    return prof, have


def estimate_rows(prof, have):
    """[t, quantity, coarse, medium, fine, observed order, error estimate of the finest]."""
    rows = []
    for t in TIMES:
        if not have[t]:
            continue
        quantities = []
        for ys in Y_SAMPLES:
            vals = [float(np.interp(ys, *prof[(r, t)][:2])) for r in have[t]]
            quantities.append((f"T(y = {ys:g} m)", vals))
        quantities.append(("cross-section mean T", [section_mean(*prof[(r, t)]) for r in have[t]]))
        for name, vals in quantities:
            by_res = dict(zip(have[t], vals))
            row = [t, name] + [by_res.get(r, float("nan")) for r in ("coarse", "medium", "fine")]
            if len(vals) == 3:
                p, err = richardson(*vals)
                row += [p, err]
            elif len(vals) == 2:
                # Two levels: |finer - coarser| bounds the finer's error
                # for any order p >= 1 (it is (2^p - 1) times the estimate).
                row += [float("nan"), abs(vals[1] - vals[0])]
            else:
                row += [float("nan"), float("nan")]
            rows.append(row)
    return rows


def finest(row):
    """(value, resolution) of the finest grid in an estimate row."""
    for res, v in zip(("fine", "medium", "coarse"), (row[4], row[3], row[2])):
        if not math.isnan(v):
            return v, res
    return float("nan"), ""


def compare_backends(out, runs, order, rows, backend):
    """Both backends' finest values with their estimates, side by side, and
    their profiles on the same axes (when the other backend's runs exist)."""
    here = os.path.basename(os.path.normpath(runs[order[0]])).split("_", 1)[0]
    other_runs = {r: sibling(runs[r], backend) for r in order}
    other_runs = {r: d for r, d in other_runs.items() if d}
    if here == backend or not other_runs:
        return
    other_order = [r for r in ("coarse", "medium", "fine") if r in other_runs]
    oprof, ohave = profiles(other_runs, other_order)
    orows = {(r[0], r[1]): r for r in estimate_rows(oprof, ohave)}
    table = []
    for r in rows:
        o = orows.get((r[0], r[1]))
        if o is None:
            continue
        (va, ra), (vb, rb) = finest(r), finest(o)
        table.append([r[0], r[1], va, ra, r[6], vb, rb, o[6], vb - va,
                      abs(vb - va) <= (r[6] if not math.isnan(r[6]) else 0) + (o[6] if not math.isnan(o[6]) else 0)])
    T.write_table(f"{out}/backends", ["t [s]", "quantity", f"{here} [K]", f"{here} grid", f"{here} estimate [K]",
                                      f"{backend} [K]", f"{backend} grid", f"{backend} estimate [K]",
                                      f"{backend} - {here} [K]", "within the sum of the estimates"], table)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for t in TIMES:
        if not ohave[t]:
            continue
        res = ohave[t][-1]
        yb, vb, _ = oprof[(res, t)]
        l, = ax[0].plot(vb, yb, "--", label=f"{backend} ({res}), t = {t:g} s")
        ax[1].plot(vb[yb < 0.011], yb[yb < 0.011] * 1000, "s", color=l.get_color(), ms=4)
        mine = [r for r in order if (r, t) in PROF_HERE]
        if mine:
            ya, va, _ = PROF_HERE[(mine[-1], t)]
            ax[0].plot(va, ya, "-", color=l.get_color(), lw=0.9, label=f"{here} ({mine[-1]})")
            ax[1].plot(va[ya < 0.011], ya[ya < 0.011] * 1000, "o", color=l.get_color(), ms=4, mfc="none")
        yy = np.linspace(0, 0.01, 200)
        ax[1].plot(wall_layer(yy, t), yy * 1000, color=l.get_color(), lw=0.6)
    ax[0].axvline(420, color="grey", ls="-.", lw=0.8, label="paper: ~420 K")
    ax[0].set_xlabel("T [K]"); ax[0].set_ylabel("y [m]"); ax[0].legend(fontsize=7)
    ax[0].set_title(f"T across x = 2 m: {here} (solid) and {backend} (dashed)")
    ax[1].set_xlabel("T [K]"); ax[1].set_ylabel("y [mm]")
    ax[1].set_title("bottom wall layer: erfc (lines), o " + here + ", s " + backend)
    fig.tight_layout(); fig.savefig(f"{out}/profiles_x2_backends.png", dpi=110)


PROF_HERE = {}


def gap_zigzag(out, runs, order):
    """Cell-to-cell oscillation of u_x on the grid line y = 0.5 m through the
    first gap (1 < x < 2 m): the largest |u_i - (u_{i-1} + u_{i+1})/2| against
    the largest speed there, and how often the second difference changes
    sign from one node (or cell) to the next (near 0 for a smooth profile)."""
    rows = []
    for res in order:
        for t in TIMES:
            m = maybe_at_time(runs[res], "fluid", t)
            if m is None:
                continue
            x, u = T.line(m, 1, 0.5, "velocity", component=0)
            sel = (x > 1.0) & (x < 2.0)
            x, u = x[sel], u[sel]
            if len(u) < 4:
                continue
            second = u[1:-1] - 0.5 * (u[:-2] + u[2:])
            alternating = float(np.mean(np.sign(second[1:]) != np.sign(second[:-1])))
            rows.append([res, t, float(np.abs(u).max()), float(np.abs(second).max()),
                         float(np.abs(second).max() / np.abs(u).max()), alternating, len(u)])
    T.write_table(f"{out}/gap_zigzag", ["resolution", "t [s]", "max u_x [m/s]",
                                        "max |u_i - (u_i-1 + u_i+1)/2| [m/s]", "relative to max u_x",
                                        "fraction of sign changes of the second difference", "points"], rows)


def main(out, *pairs):
    runs = dict(p.split("=", 1) for p in pairs)
    if not runs:
        raise SystemExit("no asperities runs found: run scripts/benchmark.sh asperities first")
    order = [r for r in ("coarse", "medium", "fine") if r in runs]
    prof, have = profiles(runs, order)
    PROF_HERE.update(prof)
    best_t = {t: have[t][-1] for t in TIMES if have[t]}
    # Profiles at x = 2 m.
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for t in best_t:
        y, v, _ = prof[(best_t[t], t)]
        l, = ax[0].plot(v, y, label=f"t = {t:g} s ({best_t[t]})")
        for res, style in zip(have[t][:-1], [":", "--"]):
            yc, vc, _ = prof[(res, t)]
            ax[0].plot(vc, yc, style, color=l.get_color(), lw=0.8)
        yy = np.linspace(0, 0.01, 200)
        ax[1].plot(wall_layer(yy, t), yy * 1000, color=l.get_color(), lw=0.8)
        ax[1].plot(v[y < 0.011], y[y < 0.011] * 1000, "o", color=l.get_color(), ms=4)
    ax[0].axvline(420, color="grey", ls="-.", lw=0.8, label="paper: ~420 K")
    ax[0].set_xlabel("T [K]"); ax[0].set_ylabel("y [m]")
    ax[0].set_title("T across x = 2 m (dotted/dashed: coarser grids)")
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("T [K]"); ax[1].set_ylabel("y [mm]")
    ax[1].set_title("bottom wall layer: erfc conduction (lines) vs nodes")
    fig.tight_layout(); fig.savefig(f"{out}/profiles_x2.png", dpi=110)

    # Values with error estimates.
    rows = estimate_rows(prof, have)
    exact_mean = {t: T_IN + 2 * (T_WALL - T_IN) * 2 * math.sqrt(KAPPA_F * t / math.pi) for t in TIMES}
    table = rows + [[t, "conduction-only mean (erfc layers)", exact_mean[t], "", "", "", ""] for t in TIMES]
    header = ["t [s]", "quantity"] + [f"{r} [K]" for r in ("coarse", "medium", "fine")] + [
        "observed order", "error estimate of the finest [K] (Richardson; |finer - coarser| with two levels)"]
    T.write_table(f"{out}/profile_x2", header, table)
    compare_backends(out, runs, order, rows, "openfoam")
    gap_zigzag(out, runs, order)

    # Snapshots (finest run).
    fig, ax = plt.subplots(len(TIMES), 2, figsize=(13, 2.4 * len(TIMES)))
    for i, t in enumerate(TIMES):
        if t not in best_t:
            continue
        m = T.at_time(runs[best_t[t]], "fluid", t)
        tri = T.linear_cells(m)
        p = m.points
        if T.is_cell_data(m, "temperature"):
            # One value a cell: both triangles of a quad get it.
            _, tc = T.sample(m, "temperature")
            args, kw = (), dict(facecolors=np.concatenate([tc, tc]))
            speed = np.concatenate([T.speed(m)] * 2)
        else:
            args, kw = (m.point_data["temperature"],), dict(shading="gouraud")
            speed = T.speed(m)
        pc = ax[i, 0].tripcolor(p[:, 0], p[:, 1], tri, *args, cmap="coolwarm", vmin=T_IN, vmax=T_WALL, **kw)
        fig.colorbar(pc, ax=ax[i, 0]); ax[i, 0].set_aspect("equal")
        ax[i, 0].set_title(f"T [K], t = {t:g} s ({best_t[t]})")
        if T.is_cell_data(m, "temperature"):
            pc = ax[i, 1].tripcolor(p[:, 0], p[:, 1], tri, facecolors=speed)
        else:
            pc = ax[i, 1].tripcolor(p[:, 0], p[:, 1], tri, speed, shading="gouraud")
        fig.colorbar(pc, ax=ax[i, 1]); ax[i, 1].set_aspect("equal")
        ax[i, 1].set_title(f"|u| [m/s], t = {t:g} s")
        for a in ax[i]:
            a.axvline(X_PROBE, color="k", lw=0.5)
    fig.tight_layout(); fig.savefig(f"{out}/snapshots.png", dpi=100)

    # Solid response.
    dT_base = T_WALL - T_ROCK
    contact = (math.sqrt(K_S * RHO_S * C_S) * T_ROCK + math.sqrt(K_F * RHO_F * C_F) * T_IN) / (
        math.sqrt(K_S * RHO_S * C_S) + math.sqrt(K_F * RHO_F * C_F))
    hand = {
        "clamped base, all strain zero: -E a dT/(1-2nu), dT = 100 K": -E * ALPHA_S * dT_base / (1 - 2 * NU),
        "thin heated layer, free to rise: -E a dT/(1-nu), dT = 100 K": -E * ALPHA_S * dT_base / (1 - NU),
        f"wetted face cooled to the contact T {contact:.1f} K: E a dT/(1-nu)":
            E * ALPHA_S * (T_ROCK - contact) / (1 - NU),
    }
    srows = []
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for res in order:
        vm, smin, smax, dmax, lift, tt = [], [], [], [], [], []
        for t in TIMES:
            m = maybe_at_time(runs[res], "solid", t)
            if m is None:
                continue
            tt.append(t)
            s = np.vstack([np.asarray(b) for b in m.cell_data["stress"]])
            v = np.concatenate([np.asarray(b).ravel() for b in m.cell_data["von_mises_stress"]])
            d = np.asarray(m.point_data["displacement"])
            inplane = s[:, [0, 1, 3]]
            vm.append(v.max()); smin.append(inplane[:, :2].min()); smax.append(inplane[:, :2].max())
            dmax.append(np.hypot(d[:, 0], d[:, 1]).max())
            # Lift of the bottom asperities' tops (y = 0.25 m): the heated base layer's expansion.
            top = np.abs(m.points[:, 1] - 0.25) < 1e-9
            lift.append(d[top, 1].mean())
            temp = np.asarray(m.point_data["temperature"])
            srows.append([res, t, v.max(), inplane[:, :2].min(), inplane[:, :2].max(), dmax[-1], lift[-1],
                          temp.min(), temp.max(), temp.mean()])
        ax[0].plot(tt, np.array(smin) / 1e6, "o-", label=f"min normal stress ({res})")
        ax[0].plot(tt, np.array(smax) / 1e6, "s--", label=f"max normal stress ({res})")
        ax[1].plot(tt, np.array(lift) * 1e6, "o-", label=f"FE ({res})")
    ts = np.linspace(0.05, 4, 100)
    # Lift: the heated base layer (penetration 2 sqrt(kappa t/pi) of a 100 K
    # step) expands by (1+nu)/(1-nu) alpha dT in y under lateral constraint.
    lift_hand = (1 + NU) / (1 - NU) * ALPHA_S * dT_base * 2 * np.sqrt(KAPPA_S * ts / np.pi)
    ax[1].plot(ts, lift_hand * 1e6, "k-", label="hand: (1+nu)/(1-nu) a dT 2 sqrt(kt/pi)")
    for name, val in hand.items():
        ax[0].axhline(val / 1e6, color="grey", lw=0.6, ls=":")
    ax[0].set_xlabel("t [s]"); ax[0].set_ylabel("stress [MPa]"); ax[0].legend(fontsize=7)
    ax[0].set_title("in-plane normal stress extremes (cell centres); dotted: hand estimates")
    ax[1].set_xlabel("t [s]"); ax[1].set_ylabel("lift of the bottom asperities' tops [um]")
    ax[1].legend(fontsize=8); ax[1].set_title("displacement")
    fig.tight_layout(); fig.savefig(f"{out}/solid_response.png", dpi=110)
    for name, val in hand.items():
        srows.append(["hand", "", name, val, "", "", "", "", "", ""])
    for t in TIMES:
        srows.append(["hand", t, "lift (1+nu)/(1-nu) a dT 2 sqrt(kappa t/pi)", "", "", "",
                      float((1 + NU) / (1 - NU) * ALPHA_S * dT_base * 2 * math.sqrt(KAPPA_S * t / math.pi)),
                      "", "", ""])
    T.write_table(f"{out}/solid", ["resolution", "t [s]", "max von Mises [Pa]", "min normal stress [Pa]",
                                   "max normal stress [Pa]", "max |d| [m]", "lift of bottom tops [m]",
                                   "solid T min [K]", "solid T max [K]", "solid T mean [K]"], srows)

    # Iterations and run times.
    irows = []
    for res in order:
        s = T.steps(runs[res])
        it = s["iterations"]
        irows.append([res, len(it), int(it.sum()), float(it.mean()), int(it.max()), int((~s["converged"]).sum()),
                      float(-s["heat_rate"][-1]), T.run_seconds(runs[res])])
    T.write_table(f"{out}/iterations", ["resolution", "steps", "coupling iterations", "mean per step",
                                        "max per step", "unconverged steps", "heat out of the rocks at 4 s [W/m]",
                                        "run wall time [s]"], irows)
    for r in rows:
        if r[1] in ("T(y = 0.5 m)", "cross-section mean T"):
            print(f"t={r[0]}: {r[1]} = {[round(float(v), 3) for v in r[2:5]]} (order {r[5]}, err {r[6]})")


if __name__ == "__main__":
    main(*sys.argv[1:])
