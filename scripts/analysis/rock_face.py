"""The coupled rock face (cases/rock_face/tfsi.toml) against the exact 1D
solution of two semi-infinite bodies in contact, rock at 373 K and still
water at 323 K:

    T_c      = (e_r T_r + e_w T_w) / (e_r + e_w),  e = sqrt(k rho c)   (the face, constant)
    T(d, t)  = T_r + (T_c - T_r) erfc(d / (2 sqrt(kappa_r t)))         (rock, depth d)
    sigma_xx = -E alpha (T - T_ref) / (1 - nu)                          (rollers: u_x = 0)
    u_y      = (1 + nu) / (1 - nu) alpha (T_c - T_r) 2 sqrt(kappa_r t / pi)   (the face)
    Q(t)     = 2 (T_r - T_w) e_r e_w / (e_r + e_w) sqrt(t / pi)         (heat out, J/m^2)

(the solid's reported heat rate is its own share of Q when the fluid also
stores heat in the overlap: rho_s c_s / (rho_s c_s + rho_f c_f)).

If the fluid stores heat in the overlap (`[fluid.overlap] heat_storage =
true`, the paper's formulation) the rock's rho c is rho_s c_s + rho_f c_f
there, and the same formulas with that capacity are the exact solution of
the discretised model; the script prints both.

    python3 scripts/analysis/rock_face.py RUN [RUN ...]

Needs meshio and numpy.
"""

import math
import os
import sys
import tomllib

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "figures"))
import tfsi_out as T  # noqa: E402

T_ROCK, T_WATER = 373.0, 323.0


def hand(case, stored):
    """The exact solution's constants for the run's materials; `stored`:
    the water's heat storage counted in the rock."""
    s, f = case["solid"]["material"], case["fluid"]["material"]
    rc = s["density"] * s["specific_heat"]
    # The solid's own share of the heat the overlap gives off.
    share = 1.0
    if stored:
        share = rc / (rc + f["density"] * f["specific_heat"])
        rc += f["density"] * f["specific_heat"]
    k = s["thermal_conductivity"]
    e_r = math.sqrt(k * rc)
    e_w = math.sqrt(f["conductivity"] * f["density"] * f["specific_heat"])
    t_c = (e_r * T_ROCK + e_w * T_WATER) / (e_r + e_w)
    factor = s["thermal_expansion"] / (1.0 - s["poisson_ratio"])
    return {
        "T_c": t_c,
        "kappa": k / rc,
        "sigma": lambda temp: -s["youngs_modulus"] * factor * (temp - s["reference_temperature"]),
        "lift": lambda t: (1.0 + s["poisson_ratio"]) * factor * (t_c - T_ROCK)
        * 2.0 * math.sqrt(k / rc * t / math.pi),
        "heat": lambda t: share * 2.0 * (T_ROCK - T_WATER) * e_r * e_w / (e_r + e_w)
        * math.sqrt(t / math.pi),
    }


def face_state(mesh, top):
    """Face temperature and vertical motion (node means on y = top), and the
    top cells' sigma_xx with their centres' depth."""
    pts = mesh.points
    on_top = np.abs(pts[:, 1] - top) < 1e-12
    temp = np.asarray(mesh.point_data["temperature"])[on_top].mean()
    uy = np.asarray(mesh.point_data["displacement"])[on_top, 1].mean()
    conn = np.vstack([b.data for b in mesh.cells])
    centres = pts[conn].mean(axis=1)
    stress = np.vstack([np.asarray(b) for b in mesh.cell_data["stress"]])
    row = np.abs(centres[:, 1] - centres[:, 1].max()) < 1e-12
    return temp, uy, stress[row, 0].mean(), top - centres[row, 1].mean()


def compare(run):
    with open(os.path.join(run, "tfsi.toml"), "rb") as f:
        case = tomllib.load(f)
    stored = case["fluid"].get("overlap", {}).get("heat_storage", True)
    h = hand(case, stored)
    other = hand(case, not stored)
    solid_mesh = case["solid"]["mesh"]
    top, width = solid_mesh["upper"][1], solid_mesh["upper"][0] - solid_mesh["lower"][0]
    steps = T.steps(run)
    heat = np.cumsum(-steps["heat_rate"] * np.diff(np.concatenate([[0.0], steps["time"]])))
    print(f"{run}: heat_storage = {str(stored).lower()}; exact T_c = {h['T_c']:.2f} K "
          f"(with heat_storage = {str(not stored).lower()}: {other['T_c']:.2f} K); "
          f"{int(steps['iterations'].sum())} coupling iterations in {len(steps['time'])} steps")
    print("| t [s] | face T FE / exact [K] | top cell sigma_xx FE / exact at its depth [MPa] "
          "| face motion FE / exact [um] | heat out FE / exact [J/m^2] |")
    print("|---|---|---|---|---|")
    for t, path in T.series(run, "solid"):
        if t <= 0.0:
            continue
        import meshio
        temp, uy, sxx, depth = face_state(meshio.read(path), top)
        t_depth = T_ROCK + (h["T_c"] - T_ROCK) * math.erfc(depth / (2.0 * math.sqrt(h["kappa"] * t)))
        i = int(np.argmin(np.abs(steps["time"] - t)))
        print(f"| {t:g} | {temp:.2f} / {h['T_c']:.2f} | {sxx / 1e6:.4f} / {h['sigma'](t_depth) / 1e6:.4f} "
              f"| {uy * 1e6:.4f} / {h['lift'](t) * 1e6:.4f} | {heat[i] / width:.0f} / {h['heat'](t):.0f} |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    for r in sys.argv[1:]:
        compare(r)
