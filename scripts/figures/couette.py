"""Benchmark 3.1 (Couette flow): velocity and temperature across the channel
against the analytic lines; error table.

    python3 scripts/figures/couette.py RUN_DIR OUT_DIR
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import tfsi_out as T

H, D, U, MU, KF, KS = 0.05, 0.05, 0.05, 1.0, 0.1, 237.0


def main(run, out):
    t, mesh = T.last(run, "fluid")
    y, u = T.line(mesh, 0, 0.05, "velocity", component=0)
    _, temp = T.line(mesh, 0, 0.05, "temperature")
    bump = MU * U * U / (2 * KF)
    # The plate conducts the heat the channel passes up: its underside sits
    # below 283 K (series conduction); the paper's line takes 283 K there.
    ti = (KF * (273 + bump) + KS * H / D * 283) / (KF + KS * H / D)
    ys = np.linspace(0, H, 201)
    eta = ys / H
    u_exact = lambda e: U * e
    t_exact = lambda e, top: 273 + (top - 273) * e + bump * e * (1 - e)
    ch = y <= H + 1e-12
    e_u = np.abs(u[ch] - u_exact(y[ch] / H)).max()
    e_t = np.abs(temp[ch] - t_exact(y[ch] / H, ti)).max()
    e_t_paper = np.abs(temp[ch] - t_exact(y[ch] / H, 283.0)).max()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(u_exact(eta), ys, "k-", label="analytic u = U y/h")
    ax[0].plot(u, y, "o", ms=3, label="coupled (built-in fluid)")
    ax[0].axhline(H, color="grey", lw=0.5)
    ax[0].set_xlabel("u [m/s]"); ax[0].set_ylabel("y [m]"); ax[0].legend()
    ax[0].set_title("Couette: velocity at x = 0.05 m")
    ax[1].plot(t_exact(eta, ti), ys, "k-", label="analytic (plate conducts)")
    ax[1].plot(t_exact(eta, 283.0), ys, "k:", label="analytic, 283 K at y = h")
    ax[1].plot(temp[ch], y[ch], "o", ms=3, label="coupled")
    ax[1].set_xlabel("T [K]"); ax[1].legend()
    ax[1].set_title("temperature in the channel")
    fig.tight_layout()
    fig.savefig(f"{out}/profiles.png", dpi=120)
    s = T.steps(run)
    T.write_table(
        f"{out}/errors",
        ["quantity", "value"],
        [
            ["u Linf error [m/s]", float(e_u)],
            ["T Linf error vs plate-conduction line [K]", float(e_t)],
            ["T Linf error vs 283 K line [K]", float(e_t_paper)],
            ["viscous heating bump mu U^2/(8k) [K]", bump / 4],
            ["coupling iterations", int(s["iterations"].sum())],
            ["steps not converged to the tolerance", int((~s["converged"]).sum())],
            ["final relative temperature residual", float(s["residual_temperature_rel"][-1])],
            ["shear force on plate [N/m] (exact -mu U/h * 0.1 = -0.1)", float(s["force_x"][-1])],
            ["run wall time [s]", T.run_seconds(run)],
        ],
    )
    print(f"couette: u Linf {e_u:.3e} m/s, T Linf {e_t:.3e} K, iterations {int(s['iterations'].sum())}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
