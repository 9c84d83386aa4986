"""Benchmark 3.1 (Couette flow): velocity and temperature across the channel
against the analytic lines; error table.

    python3 scripts/figures/couette.py RUN_DIR OUT_DIR
    python3 scripts/figures/couette.py --compare OUT_DIR RUN_DIR [RUN_DIR ...]

--compare draws several runs (e.g. both fluid backends at one resolution) on
the same axes and writes their errors side by side (one column per run,
named after the run directory, e.g. builtin_medium, openfoam_medium).
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import tfsi_out as T

H, D, U, MU, KF, KS = 0.05, 0.05, 0.05, 1.0, 0.1, 237.0
BUMP = MU * U * U / (2 * KF)
# The plate conducts the heat the channel passes up: its underside sits
# below 283 K (series conduction); the paper's line takes 283 K there.
T_IFACE = (KF * (273 + BUMP) + KS * H / D * 283) / (KF + KS * H / D)


def u_exact(e):
    return U * e


def t_exact(e, top):
    return 273 + (top - 273) * e + BUMP * e * (1 - e)


def measure(run):
    """Profiles at x = 0.05 m and the error table's rows of one run."""
    _, mesh = T.last(run, "fluid")
    y, u = T.line(mesh, 0, 0.05, "velocity", component=0)
    _, temp = T.line(mesh, 0, 0.05, "temperature")
    ch = y <= H + 1e-12
    e_u = np.abs(u[ch] - u_exact(y[ch] / H)).max()
    e_t = np.abs(temp[ch] - t_exact(y[ch] / H, T_IFACE)).max()
    e_t_paper = np.abs(temp[ch] - t_exact(y[ch] / H, 283.0)).max()
    s = T.steps(run)
    coupling, wall = T.coupling_rows(run)
    rows = [
        ["u Linf error [m/s]", float(e_u)],
        ["T Linf error vs plate-conduction line [K]", float(e_t)],
        ["T Linf error vs 283 K line [K]", float(e_t_paper)],
        ["viscous heating bump mu U^2/(8k) [K]", BUMP / 4],
        *coupling,
        ["shear force on plate [N/m] (exact -mu U/h * 0.1 = -0.1)", float(s["force_x"][-1])],
        wall,
    ]
    kind = "cell centres" if T.is_cell_data(mesh, "temperature") else "nodes"
    return dict(y=y, u=u, temp=temp, ch=ch, rows=rows, e_u=e_u, e_t=e_t, kind=kind,
                iterations=int(s["iterations"].sum()))


def plot(runs, measured, path):
    ys = np.linspace(0, H, 201)
    eta = ys / H
    single = len(runs) == 1
    if single:
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    else:
        # Several runs: the profiles, and below them the errors, which the
        # profiles' scale hides.
        fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
        ax, err = axes[0], axes[1]
        for (run, m), marker in zip(zip(runs, measured), "os^v"):
            ch, y = m["ch"], m["y"][m["ch"]]
            err[0].plot(m["u"][ch] - u_exact(y / H), y, marker + "-", ms=3, label=T.run_label(run))
            err[1].plot(m["temp"][ch] - t_exact(y / H, T_IFACE), y, marker + "-", ms=3, label=T.run_label(run))
        err[0].set_xlabel("u - U y/h [m/s]"); err[0].set_ylabel("y [m]")
        err[1].set_xlabel("T - analytic (plate conducts) [K]")
        for e in err:
            e.axvline(0, color="k", lw=0.5); e.legend()
        err[0].set_title("velocity error in the channel")
        err[1].set_title("temperature error in the channel")
    ax[0].plot(u_exact(eta), ys, "k-", label="analytic u = U y/h")
    ax[1].plot(t_exact(eta, T_IFACE), ys, "k-", label="analytic (plate conducts)")
    ax[1].plot(t_exact(eta, 283.0), ys, "k:", label="analytic, 283 K at y = h")
    for (run, m), marker in zip(zip(runs, measured), "os^v"):
        name = "coupled" if single else f"{T.run_label(run)} ({m['kind']})"
        ax[0].plot(m["u"], m["y"], marker, ms=3, mfc="none" if not single else None,
                   label="coupled (built-in fluid)" if single and m["kind"] == "nodes" else name)
        ax[1].plot(m["temp"][m["ch"]], m["y"][m["ch"]], marker, ms=3,
                   mfc="none" if not single else None, label=name)
    ax[0].axhline(H, color="grey", lw=0.5)
    ax[0].set_xlabel("u [m/s]"); ax[0].set_ylabel("y [m]"); ax[0].legend()
    ax[0].set_title("Couette: velocity at x = 0.05 m")
    ax[1].set_xlabel("T [K]"); ax[1].legend()
    ax[1].set_title("temperature in the channel")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(run, out):
    m = measure(run)
    plot([run], [m], f"{out}/profiles.png")
    T.write_table(f"{out}/errors", ["quantity", "value"], m["rows"])
    print(f"couette: u Linf {m['e_u']:.3e} m/s, T Linf {m['e_t']:.3e} K, iterations {m['iterations']}")


def compare(out, *runs):
    measured = [measure(r) for r in runs]
    plot(runs, measured, f"{out}/profiles.png")
    T.write_comparison(f"{out}/errors", runs, [m["rows"] for m in measured])
    for r, m in zip(runs, measured):
        print(f"couette {T.run_label(r)}: u Linf {m['e_u']:.3e} m/s, T Linf {m['e_t']:.3e} K, "
              f"iterations {m['iterations']}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--compare":
        compare(*sys.argv[2:])
    else:
        main(*sys.argv[1:3])
