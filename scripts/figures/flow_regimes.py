"""Benchmark 3.3 (flow regimes): inlet profile against the Poiseuille
parabola, peak speeds in the constriction against the paper, speed and
temperature snapshots at t = 0.2 and 0.8 s, Peclet numbers, centreline
temperature profiles, heat into the asperities; tables.

    python3 scripts/figures/flow_regimes.py OUT_DIR SLOW_RUN MODERATE_RUN FAST_RUN
    python3 scripts/figures/flow_regimes.py --compare OUT_DIR SET_DIR [SET_DIR ...]

--compare puts several sets of the three regimes side by side (each SET_DIR
holds slow/, moderate/, fast/, e.g. runs/benchmarks/flow_regimes/builtin_medium
and openfoam_medium, or one backend's coarse, medium and fine): the gap's
velocity profile and the centreline temperature on the same axes, and one
table with every set's numbers (the set named by its directory).
"""

import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import tfsi_out as T

H, L = 1e-3, 8e-3
X0, X1, HA = 3e-3, 5e-3, 3e-4       # asperities: x range and height
RHO, C, K = 1000.0, 4200.0, 0.6
ALPHA = K / (RHO * C)               # thermal diffusivity of water, m^2/s
REGIMES = [("slow", 5.0, 0.03), ("moderate", 250.0, 1.6), ("fast", 500.0, 3.0)]
SNAPSHOTS = [0.2, 0.8]


def grid(mesh, field, component=None):
    """A field on the structured grid of its sample points (the Q2 nodes of
    the built-in fluid, the cell centres of OpenFOAM's): (x, y, V[ny, nx])."""
    p, values = T.sample(mesh, field)
    if component is not None:
        values = values[:, component]
    xs = np.unique(np.round(p[:, 0], 12))
    ys = np.unique(np.round(p[:, 1], 12))
    ix = np.searchsorted(xs, np.round(p[:, 0], 12))
    iy = np.searchsorted(ys, np.round(p[:, 1], 12))
    v = np.full((len(ys), len(xs)), np.nan)
    v[iy, ix] = values
    return xs, ys, v


def in_gap(p):
    """Nodes of the constriction that are fluid (between the asperities)."""
    return (p[:, 0] >= X0) & (p[:, 0] <= X1) & (p[:, 1] > HA) & (p[:, 1] < H - HA)


def inlet(v0, y):
    return 100 * v0 * (H - y) * y


def gap_developed(v0, y):
    """Developed Poiseuille flow through the gap carrying the inlet's flow
    rate (its peak 2.5x the inlet's)."""
    w = H - 2 * HA
    q = 100 * v0 * H**3 / 6
    s = y - HA
    return np.where((s >= 0) & (s <= w), 6 * q / w**3 * s * (w - s), 0.0)


def measure(run, v0):
    """Everything the tables and figures take from one regime's run."""
    inlet_peak = inlet(v0, H / 2)
    mean_inlet = 100 * v0 * H**3 / 6 / H
    m02 = T.at_time(run, "fluid", 0.2)
    # A short check run may stop at 0.2 s: its 0.8 s columns stay empty.
    try:
        m08 = T.at_time(run, "fluid", 0.8)
    except SystemExit:
        m08 = None
    # Inlet profile at x = 0.01 cm (the paper's Figure 11), t = 0.2 s.
    y, u = T.line(m02, 0, 1e-4, "velocity", component=0)
    inlet_err = np.abs(u - inlet(v0, y)).max() / inlet_peak
    peaks = [T.speed(m)[in_gap(T.sample(m, "velocity")[0])].max() if m is not None else float("nan")
             for m in (m02, m08)]
    # Across the middle of the gap, x = 0.4 cm, at the last snapshot.
    mg = m08 if m08 is not None else m02
    gy, gu = T.line(mg, 0, 0.5 * (X0 + X1), "velocity", component=0)
    # Peclet numbers: mean inlet speed over the channel height, and the
    # constriction's peak speed over the gap width.
    pe_h = mean_inlet * H / ALPHA
    pe_gap = peaks[0] * (H - 2 * HA) / ALPHA
    # Centreline temperature: upstream (x = 0.2 cm) and downstream
    # (x = 0.6 cm) of the asperities, 1 mm from their faces.
    cl = {}
    for t, m in zip(SNAPSHOTS, (m02, m08)):
        if m is None:
            cl[(t, "up")] = cl[(t, "down")] = float("nan")
            continue
        x, temp = T.line(m, 1, H / 2, "temperature")
        cl[t] = (x, temp)
        cl[(t, "up")], cl[(t, "down")] = np.interp(2e-3, x, temp), np.interp(6e-3, x, temp)
    s = T.steps(run)
    ms = T.at_time(run, "solid", 0.8 if m08 is not None else 0.2)
    t_solid = np.asarray(ms.point_data["temperature"])
    return dict(m02=m02, m08=m08, y=y, u=u, inlet_peak=inlet_peak, inlet_err=float(inlet_err),
                peaks=peaks, overall=T.speed(m02).max(), gap=(gy, gu), pe_h=pe_h, pe_gap=pe_gap,
                cl=cl, steps=s, t_solid=t_solid, wall=T.run_seconds(run),
                kind="cell centres" if T.is_cell_data(m02, "velocity") else "nodes")


def main(out, *runs):
    # Regimes not run (yet) at this resolution are left out of the figures.
    present = [(reg, run) for reg, run in zip(REGIMES, runs) if os.path.isfile(os.path.join(run, "fluid.pvd"))]
    if not present:
        raise SystemExit(f"no flow_regimes runs in {runs}: run scripts/benchmark.sh flow_regimes first")
    rows, iter_rows = [], []
    fig_in, ax_in = plt.subplots(figsize=(5, 4))
    fig_sp, ax_sp = plt.subplots(3, 1, figsize=(9, 5.5))
    fig_t, ax_t = plt.subplots(3, 2, figsize=(12, 5))
    fig_c, ax_c = plt.subplots(1, 3, figsize=(14, 4))
    fig_q, ax_q = plt.subplots(figsize=(6, 4))
    for r, ((name, v0, paper_peak), run) in enumerate(present):
        d = measure(run, v0)
        m02, m08, cl, peaks = d["m02"], d["m08"], d["cl"], d["peaks"]
        ys = np.linspace(0, H, 101)
        ax_in.plot(inlet(v0, ys) * 100 / d["inlet_peak"], ys * 100, "k-", lw=0.8,
                   label="100 v0 (H - y) y" if r == 0 else None)
        ax_in.plot(d["u"] * 100 / d["inlet_peak"], d["y"] * 100, "o", ms=3, label=f"{name} (v0 = {v0:g})")
        for t in SNAPSHOTS:
            if t in cl:
                ax_c[r].plot(cl[t][0] * 100, cl[t][1], label=f"t = {t} s")
        ax_c[r].axvspan(X0 * 100, X1 * 100, color="grey", alpha=0.2, label="asperities")
        ax_c[r].set_title(f"{name}: v0 = {v0:g}, Pe_H = {d['pe_h']:.3g}")
        ax_c[r].set_xlabel("x [cm]"); ax_c[r].set_ylabel("T at y = H/2 [K]")
        ax_c[r].legend()
        # Speed with streamlines at 0.2 s.
        xs, ysg, ux = grid(m02, "velocity", 0)
        _, _, uy = grid(m02, "velocity", 1)
        sp = np.hypot(ux, uy)
        # No streamlines inside the rock, where the penalty holds the water at rest.
        _, _, chi = grid(m02, "solid_fraction")
        ux = np.ma.masked_where(chi > 0.5, ux)
        uy = np.ma.masked_where(chi > 0.5, uy)
        pc = ax_sp[r].pcolormesh(xs * 100, ysg * 100, sp * 100, shading="gouraud", cmap="viridis")
        ax_sp[r].streamplot(xs * 100, ysg * 100, ux, uy, color="w", linewidth=0.5, density=1.2)
        ax_sp[r].set_aspect("equal")
        ax_sp[r].set_title(f"{name} (v0 = {v0:g}): speed [cm/s] at t = 0.2 s, peak in gap {peaks[0]*100:.3g} cm/s")
        fig_sp.colorbar(pc, ax=ax_sp[r], shrink=0.8)
        for c, (t, m) in enumerate(zip(SNAPSHOTS, (m02, m08))):
            if m is None:
                continue
            xs, ysg, tv = grid(m, "temperature")
            pc = ax_t[r, c].pcolormesh(xs * 100, ysg * 100, tv, shading="gouraud", cmap="coolwarm",
                                       vmin=300, vmax=550)
            ax_t[r, c].contour(xs * 100, ysg * 100, tv, levels=[350, 400, 450, 500, 540], colors="k",
                               linewidths=0.5)
            ax_t[r, c].set_aspect("equal")
            ax_t[r, c].set_title(f"{name}: T [K] at t = {t} s")
            fig_t.colorbar(pc, ax=ax_t[r, c], shrink=0.8)
        s, t_solid = d["steps"], d["t_solid"]
        ax_q.plot(s["time"], s["heat_rate"], label=name)
        rows.append([
            name, v0, d["inlet_peak"] * 100, d["inlet_err"], d["overall"] * 100, peaks[0] * 100, peaks[1] * 100,
            2.5 * d["inlet_peak"] * 100, paper_peak, d["pe_h"], d["pe_gap"],
            float(cl[(0.2, "up")]), float(cl[(0.2, "down")]),
            float(cl[(0.8, "up")]), float(cl[(0.8, "down")]),
            float(t_solid.min()), float(t_solid.max()), float(t_solid.mean()),
        ])
        it = s["iterations"]
        iter_rows.append([name, len(it), int(it.sum()), float(it.mean()), int(it.max()),
                          int((~s["converged"]).sum()), float(s["heat_rate"][-1]), d["wall"]])
    ax_in.set_xlabel("u / (25 v0 H^2) (inlet peak = 1) [-]")
    ax_in.set_ylabel("y [cm]"); ax_in.set_title("inlet profile, x = 0.01 cm, t = 0.2 s")
    ax_in.legend(fontsize=8)
    for f, n in [(fig_in, "inlet_profile"), (fig_sp, "speed_t0.2"), (fig_t, "temperature"),
                 (fig_c, "centreline_temperature")]:
        f.tight_layout()
        f.savefig(f"{out}/{n}.png", dpi=110)
    ax_q.set_xlabel("t [s]"); ax_q.set_ylabel("heat into the asperities [W/m]")
    ax_q.set_yscale("log"); ax_q.legend(); fig_q.tight_layout()
    fig_q.savefig(f"{out}/heat_rate.png", dpi=110)
    T.write_table(f"{out}/regimes", [
        "regime", "v0", "inlet peak [cm/s]", "inlet max rel. error", "max speed t=0.2 [cm/s]",
        "gap peak t=0.2 [cm/s]", "gap peak t=0.8 [cm/s]", "2.5 x inlet peak [cm/s]", "paper [cm/s]",
        "Pe_H = U_mean H/alpha", "Pe_gap = u_gap w/alpha",
        "T(0.2 cm) t=0.2 [K]", "T(0.6 cm) t=0.2 [K]", "T(0.2 cm) t=0.8 [K]", "T(0.6 cm) t=0.8 [K]",
        "solid T min t=0.8 [K]", "solid T max t=0.8 [K]", "solid T mean t=0.8 [K]"], rows)
    T.write_table(f"{out}/iterations", [
        "regime", "steps", "coupling iterations", "mean per step", "max per step", "unconverged steps",
        "heat into solid at 0.8 s [W/m]", "run wall time [s]"], iter_rows)
    for r in rows:
        print(f"{r[0]}: inlet err {r[3]:.2e}, gap peak {r[5]:.4g} cm/s (2.5x inlet {r[7]:.4g}, paper {r[8]}), "
              f"Pe_H {r[9]:.3g}, T up/down at 0.8 s {r[13]:.1f}/{r[14]:.1f} K")


def compare(out, *sets):
    """Sets of the three regimes side by side (see the module's docstring)."""
    fig_g, ax_g = plt.subplots(1, 3, figsize=(14, 4))
    fig_c, ax_c = plt.subplots(2, 3, figsize=(14, 7), sharex=True)
    rows = []
    styles = ["-", "--", ":", "-."]
    for r, (name, v0, paper_peak) in enumerate(REGIMES):
        ys = np.linspace(0, H, 201)
        ax_g[r].plot(gap_developed(v0, ys) / inlet(v0, H / 2), ys * 100, "k-", lw=0.8,
                     label="developed Poiseuille in the gap")
        ax_g[r].plot(inlet(v0, ys) / inlet(v0, H / 2), ys * 100, "k:", lw=0.8, label="inlet parabola")
        for k, d_set in enumerate(sets):
            run = os.path.join(d_set, name)
            if not os.path.isfile(os.path.join(run, "fluid.pvd")):
                continue
            d = measure(run, v0)
            label = T.run_label(d_set)
            gy, gu = d["gap"]
            tg = 0.8 if d["m08"] is not None else 0.2
            ax_g[r].plot(gu / d["inlet_peak"], gy * 100, "os^v"[k % 4], ms=3, mfc="none",
                         label=f"{label} ({d['kind']}), t = {tg} s")
            for c, t in enumerate(SNAPSHOTS):
                if t in d["cl"]:
                    x, temp = d["cl"][t]
                    ax_c[c, r].plot(x * 100, temp, styles[k % 4], label=label)
            s, ts = d["steps"], d["t_solid"]
            it = s["iterations"]
            rows.append([name, label, d["inlet_err"], d["peaks"][0] * 100, d["peaks"][1] * 100,
                         2.5 * d["inlet_peak"] * 100, paper_peak, d["pe_gap"],
                         float(d["cl"][(0.2, "down")]), float(d["cl"][(0.8, "up")]), float(d["cl"][(0.8, "down")]),
                         float(ts.mean()), float(ts.max()), float(s["heat_rate"][-1]),
                         len(it), float(it.mean()), int(it.max()), int((~s["converged"]).sum()), d["wall"]])
        ax_g[r].set_title(f"{name} (v0 = {v0:g}): u across the gap, x = 0.4 cm")
        ax_g[r].set_xlabel("u / inlet peak [-]"); ax_g[r].set_ylabel("y [cm]")
        ax_g[r].legend(fontsize=7)
        for c, t in enumerate(SNAPSHOTS):
            ax_c[c, r].axvspan(X0 * 100, X1 * 100, color="grey", alpha=0.2)
            ax_c[c, r].set_title(f"{name}: centreline T at t = {t} s")
            ax_c[c, r].set_ylabel("T at y = H/2 [K]")
            ax_c[c, r].legend(fontsize=7)
        ax_c[1, r].set_xlabel("x [cm]")
    for f, n in [(fig_g, "gap_profile"), (fig_c, "centreline_temperature")]:
        f.tight_layout()
        f.savefig(f"{out}/{n}.png", dpi=110)
    T.write_table(f"{out}/regimes", [
        "regime", "run", "inlet max rel. error", "gap peak t=0.2 [cm/s]", "gap peak t=0.8 [cm/s]",
        "2.5 x inlet peak [cm/s]", "paper [cm/s]", "Pe_gap", "T(0.6 cm) t=0.2 [K]", "T(0.2 cm) t=0.8 [K]",
        "T(0.6 cm) t=0.8 [K]", "rock T mean t=0.8 [K]", "rock T max t=0.8 [K]",
        "heat into rock t=0.8 [W/m]", "steps", "iterations mean per step", "max per step",
        "unconverged steps", "run wall time [s]"], rows)
    for r in rows:
        print(f"{r[0]} {r[1]}: gap peak {r[3]:.4g} cm/s, T down 0.8 s {r[10]:.1f} K, "
              f"rock mean/max {r[11]:.1f}/{r[12]:.1f} K, heat {r[13]:.4g} W/m")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--compare":
        compare(*sys.argv[2:])
    else:
        main(sys.argv[1], *sys.argv[2:5])
