"""Benchmark 3.2 (two blocks): temperature along mid-height against the
paper's lines T_f = 98.68 x + 300, T_s = 1.32 x + 309.736 (series
conduction with k_f = 0.6, k_s = 45); error table.

    python3 scripts/figures/two_blocks.py RUN_DIR OUT_DIR
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import tfsi_out as T

KF, KS, L = 0.6, 45.0, 0.1


def main(run, out):
    flux = 10.0 / (L / KF + L / KS)
    tf = lambda x: 300 + flux / KF * x
    ts = lambda x: 310 - flux / KS * (2 * L - x)
    _, fluid = T.last(run, "fluid")
    _, solid = T.last(run, "solid")
    xf, temp_f = T.line(fluid, 1, 0.05, "temperature")
    xs, temp_s = T.line(solid, 1, 0.05, "temperature")
    left = xf <= L + 1e-12
    e_f = np.abs(temp_f[left] - tf(xf[left])).max()
    e_s = np.abs(temp_s - ts(xs)).max()
    # Over every node, not only mid-height.
    e_f_all = np.abs(fluid.point_data["temperature"][fluid.points[:, 0] <= L + 1e-12]
                     - tf(fluid.points[fluid.points[:, 0] <= L + 1e-12, 0])).max()
    e_s_all = np.abs(solid.point_data["temperature"] - ts(solid.points[:, 0])).max()
    x = np.linspace(0, 2 * L, 201)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(x[x <= L], tf(x[x <= L]), "k-", label="T_f = 98.68 x + 300")
    ax[0].plot(x[x >= L], ts(x[x >= L]), "k--", label="T_s = 1.32 x + 309.736")
    ax[0].plot(xf[left], temp_f[left], "o", ms=3, label="fluid (coupled)")
    ax[0].plot(xs, temp_s, "s", ms=3, label="solid (coupled)")
    ax[0].set_xlabel("x [m]"); ax[0].set_ylabel("T [K]"); ax[0].legend()
    ax[0].set_title("two blocks: T at mid-height")
    ax[1].plot(xf[left], temp_f[left] - tf(xf[left]), "o-", ms=3, label="fluid")
    ax[1].plot(xs, temp_s - ts(xs), "s-", ms=3, label="solid")
    ax[1].set_xlabel("x [m]"); ax[1].set_ylabel("T - analytic [K]"); ax[1].legend()
    ax[1].set_title("error")
    fig.tight_layout()
    fig.savefig(f"{out}/profiles.png", dpi=120)
    s = T.steps(run)
    T.write_table(
        f"{out}/errors",
        ["quantity", "value"],
        [
            ["fluid Linf error, mid-height [K]", float(e_f)],
            ["solid Linf error, mid-height [K]", float(e_s)],
            ["fluid Linf error, all nodes [K]", float(e_f_all)],
            ["solid Linf error, all nodes [K]", float(e_s_all)],
            ["paper's Linf error [K]", 1e-5],
            ["heat rate into the solid [W/m]", float(s["heat_rate"][-1])],
            ["coupling iterations", int(s["iterations"].sum())],
            ["steps not converged to the tolerance", int((~s["converged"]).sum())],
            ["final relative temperature residual", float(s["residual_temperature_rel"][-1])],
            ["run wall time [s]", T.run_seconds(run)],
        ],
    )
    print(f"two_blocks: Linf fluid {e_f_all:.3e} K, solid {e_s_all:.3e} K")


if __name__ == "__main__":
    main(*sys.argv[1:3])
