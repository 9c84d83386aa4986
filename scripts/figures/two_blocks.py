"""Benchmark 3.2 (two blocks): temperature along mid-height against the
paper's lines T_f = 98.68 x + 300, T_s = 1.32 x + 309.736 (series
conduction with k_f = 0.6, k_s = 45); error table.

    python3 scripts/figures/two_blocks.py RUN_DIR OUT_DIR
    python3 scripts/figures/two_blocks.py --compare OUT_DIR RUN_DIR [RUN_DIR ...]

--compare draws several runs (e.g. both fluid backends at one resolution) on
the same axes and writes their errors side by side (one column per run,
named after the run directory).
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import tfsi_out as T

KF, KS, L = 0.6, 45.0, 0.1
FLUX = 10.0 / (L / KF + L / KS)


def tf(x):
    return 300 + FLUX / KF * x


def ts(x):
    return 310 - FLUX / KS * (2 * L - x)


def measure(run):
    _, fluid = T.last(run, "fluid")
    _, solid = T.last(run, "solid")
    xf, temp_f = T.line(fluid, 1, 0.05, "temperature")
    xs, temp_s = T.line(solid, 1, 0.05, "temperature")
    left = xf <= L + 1e-12
    e_f = np.abs(temp_f[left] - tf(xf[left])).max()
    e_s = np.abs(temp_s - ts(xs)).max()
    # Over every node (every cell centre for cell data), not only mid-height.
    pf, vf = T.sample(fluid, "temperature")
    fl = pf[:, 0] <= L + 1e-12
    e_f_all = np.abs(vf[fl] - tf(pf[fl, 0])).max()
    e_s_all = np.abs(solid.point_data["temperature"] - ts(solid.points[:, 0])).max()
    s = T.steps(run)
    coupling, wall = T.coupling_rows(run)
    rows = [
        ["fluid Linf error, mid-height [K]", float(e_f)],
        ["solid Linf error, mid-height [K]", float(e_s)],
        ["fluid Linf error, all nodes [K]", float(e_f_all)],
        ["solid Linf error, all nodes [K]", float(e_s_all)],
        ["paper's Linf error [K]", 1e-5],
        ["heat rate into the solid [W/m]", float(s["heat_rate"][-1])],
        *coupling,
        wall,
    ]
    kind = "cell centres" if T.is_cell_data(fluid, "temperature") else "nodes"
    return dict(xf=xf, temp_f=temp_f, left=left, xs=xs, temp_s=temp_s, rows=rows,
                e_f_all=e_f_all, e_s_all=e_s_all, kind=kind)


def plot(runs, measured, path):
    x = np.linspace(0, 2 * L, 201)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(x[x <= L], tf(x[x <= L]), "k-", label="T_f = 98.68 x + 300")
    ax[0].plot(x[x >= L], ts(x[x >= L]), "k--", label="T_s = 1.32 x + 309.736")
    single = len(runs) == 1
    for (run, m), (mf, ms) in zip(zip(runs, measured), [("o", "s"), ("^", "v"), ("<", ">")]):
        name = "" if single else f"{T.run_label(run)}: "
        lf, xf = m["left"], m["xf"]
        ax[0].plot(xf[lf], m["temp_f"][lf], mf, ms=3, mfc=None if single else "none",
                   label=f"{name}fluid (coupled{'' if single else ', ' + m['kind']})")
        ax[0].plot(m["xs"], m["temp_s"], ms, ms=3, mfc=None if single else "none",
                   label=f"{name}solid (coupled)")
        ax[1].plot(xf[lf], m["temp_f"][lf] - tf(xf[lf]), mf + "-", ms=3, label=f"{name}fluid")
        ax[1].plot(m["xs"], m["temp_s"] - ts(m["xs"]), ms + "-", ms=3, label=f"{name}solid")
    ax[0].set_xlabel("x [m]"); ax[0].set_ylabel("T [K]"); ax[0].legend(fontsize=8 if not single else None)
    ax[0].set_title("two blocks: T at mid-height")
    ax[1].set_xlabel("x [m]"); ax[1].set_ylabel("T - analytic [K]"); ax[1].legend(fontsize=8 if not single else None)
    ax[1].set_title("error")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(run, out):
    m = measure(run)
    plot([run], [m], f"{out}/profiles.png")
    T.write_table(f"{out}/errors", ["quantity", "value"], m["rows"])
    print(f"two_blocks: Linf fluid {m['e_f_all']:.3e} K, solid {m['e_s_all']:.3e} K")


def compare(out, *runs):
    measured = [measure(r) for r in runs]
    plot(runs, measured, f"{out}/profiles.png")
    T.write_comparison(f"{out}/errors", runs, [m["rows"] for m in measured])
    for r, m in zip(runs, measured):
        print(f"two_blocks {T.run_label(r)}: Linf fluid {m['e_f_all']:.3e} K, solid {m['e_s_all']:.3e} K")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--compare":
        compare(*sys.argv[2:])
    else:
        main(*sys.argv[1:3])
