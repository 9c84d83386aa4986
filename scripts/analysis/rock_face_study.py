"""How the coupled rock face (cases/rock_face) degrades when the fluid grid
does not resolve the water's layer, and how it is cut: the studies of
docs/benchmarks/asperities.md, "The rock face, coupled".

Every variant is the case with one change, written to OUT/<name>.toml and
run with the coordinator (TFSI_BIN, default target/release):

- uniform: fluid cells h = 0.25-10 mm in y, the face on a grid line
  ("aligned") or mid-cell ("cut"; grid shifted down by h/2); OpenFOAM too
  (needs OpenFOAM and the adapter, skipped without);
- shift: the graded case's grid and a uniform 2 mm one moved by +-1 um,
  so the grid line at the face lies just outside / just inside the rock;
- flowing: the strip 0.3 m long under a 10 mm channel, Poiseuille inflow
  of mean 0.1 m/s at 323 K from the left (benchmark 4's speed), graded
  or uniform fluid cells;
- oblique: a rock 40 x 20 mm inside a square fluid grid of cells h,
  rotated by 0 or 30 degrees (benchmark 4's slanted faces are cut at
  51 degrees), water on every side.

The tables give the face temperature (node mean on y = 20 mm; for the
flowing and oblique rocks at 10-30 mm of the face's 0.3 m or 40 mm, the
oblique ones with the range of the nodes), the top cells' sigma_xx and the
heat the rock gave off per face area, against the exact contact solution
(349.16 K, 0.316 MPa, 46856 J/m^2 at 1 s) where it applies.

    python3 scripts/analysis/rock_face_study.py OUT [uniform shift flowing oblique]

Needs meshio and numpy; seconds for uniform and shift, about ten minutes
for flowing and oblique on a 2-core machine.
"""

import os
import re
import subprocess
import sys
import tomllib

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "figures"))
sys.path.insert(0, os.path.dirname(__file__))
import tfsi_out as T  # noqa: E402
from rock_face import T_ROCK, hand  # noqa: E402

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
CASE = os.path.join(REPO, "cases", "rock_face")
FACE = 0.02
# The exact contact solution and the rock's rho c, from the case itself.
with open(os.path.join(CASE, "tfsi.toml"), "rb") as _f:
    _CASE = tomllib.load(_f)
_EXACT = hand(_CASE, stored=False)
T_EXACT, HEAT_EXACT = _EXACT["T_c"], _EXACT["heat"](1.0)
RHO_C_ROCK = _CASE["solid"]["material"]["density"] * _CASE["solid"]["material"]["specific_heat"]
FLUID_MESH = re.compile(r'^mesh = \{ generator = "rectangle", lower = \[0\.0, 0\.0\], upper = \[0\.004, 0\.03\].*$', re.M)


def case_text(openfoam=False):
    name = "tfsi_openfoam.toml" if openfoam else "tfsi.toml"
    with open(os.path.join(CASE, name)) as f:
        text = f.read()
    # Relative paths of the case (template, output) from OUT instead.
    return text.replace('case = "rock_face"', f'case = "{os.path.join(REPO, "foam_cases", "rock_face")}"')


def fluid_mesh(text, lower, upper, cells, extra=""):
    mesh = (f'mesh = {{ generator = "rectangle", lower = [{lower[0]:.9g}, {lower[1]:.9g}], '
            f'upper = [{upper[0]:.9g}, {upper[1]:.9g}], cells = [{cells[0]}, {cells[1]}], shape = "quad"{extra} }}')
    out, n = FLUID_MESH.subn(mesh, text)
    assert n == 1, "the case's fluid mesh line changed: update rock_face_study.py"
    return out


def solid_width(text, width, nx):
    out = text.replace("upper = [0.004, 0.02], cells = [2, 40]", f"upper = [{width}, 0.02], cells = [{nx}, 40]")
    assert out != text
    return out


def uniform(h_mm, cut):
    h = h_mm * 1e-3
    lo = -h / 2 if cut else 0.0
    n = round((0.03 - lo) / h)
    return fluid_mesh(case_text(), [0.0, lo], [0.004, lo + n * h], [2, n])


def uniform_openfoam(h_mm, cut):
    """The template's two blocks meet at Y_FACE, where its initial state
    changes from the rock's 373 K to the water's 323 K: cut, they meet half
    a cell below the face, so the cell the face cuts starts with the water."""
    text = case_text(openfoam=True)
    y_face = 0.02 - (h_mm * 1e-3 / 2 if cut else 0.0)
    nr, nw = round(y_face / (h_mm * 1e-3)), round((0.03 - y_face) / (h_mm * 1e-3))
    return text + (f"\n[fluid.parameters]\nNY = {nr + nw}\nNY_ROCK = {nr}\nNY_WATER = {nw}\n"
                   f"Y_FACE = {y_face:.9g}\nL_WATER = {0.03 - y_face:.9g}\nG_ROCK = 1\nG_WATER = 1\n")


def shifted(text, shift):
    """The fluid grid (the file's last mesh line) moved up by `shift`."""
    lines = text.split("\n")
    i = max(k for k, line in enumerate(lines) if line.startswith("mesh = "))

    def move(m):
        return f"{m.group(1)}[{m.group(2)}, {float(m.group(3)) + shift:.9g}]"

    lines[i] = re.sub(r"(lower = |upper = )\[([-0-9.e]+), ([-0-9.e]+)\]", move, lines[i])
    return "\n".join(lines)


FLOW_BOUNDARIES = """
[fluid.boundary.left]
velocity = ["6 * 0.1 * (y - 0.02) * (0.03 - y) / 1e-4 * (1 + signum(y - 0.02)) / 2", 0]
temperature = "323 + 25 * (1 + signum(0.02 - y))"

[fluid.boundary.right]
outflow = true

[fluid.boundary.top]
no_slip = true
"""


def flowing(h_mm, cut):
    text = solid_width(case_text(), 0.3, 60)
    if h_mm is None:
        graded = FLUID_MESH.search(text).group(0)
        text = text.replace(graded, graded.replace("upper = [0.004, 0.03], cells = [2, 44]",
                                                   "upper = [0.3, 0.03], cells = [60, 44]"))
    else:
        h = h_mm * 1e-3
        lo = -h / 2 if cut else 0.0
        n = round((0.03 - lo) / h)
        text = fluid_mesh(text, [0.0, lo], [0.3, lo + n * h], [60, n])
    return text.rstrip() + "\n" + FLOW_BOUNDARIES


def oblique(h_mm, degrees):
    # A square of half-size 31 mm about (20, 15) mm covers the rock and
    # 5 mm of water around it at any angle up to 30 degrees.
    text = solid_width(case_text(), 0.04, 40)
    half, n = 0.031, round(0.062 / (h_mm * 1e-3))
    return fluid_mesh(text, [0.02 - half, 0.015 - half], [0.02 + half, 0.015 + half], [n, n],
                      f", rotation = {float(degrees)}")


def run(out, name, text):
    d = os.path.join(out, name)
    toml = d + ".toml"
    text = re.sub(r'^output = ".*"$', f'output = "{name}"', text, count=1, flags=re.M)
    with open(toml, "w") as f:
        f.write(text)
    coordinator = os.path.join(os.environ.get("TFSI_BIN", os.path.join(REPO, "target", "release")), "coordinator")
    done = subprocess.run([coordinator, "up", "--quiet", toml], capture_output=True, text=True)
    if done.returncode != 0:
        print(f"{name}: coordinator failed:\n{done.stderr[-2000:]}", file=sys.stderr)
        return None
    return d


def state(d, x_range):
    """Face T mean / min / max over x_range, top cells' sigma_xx there, heat
    given off per face area (rho c of (373 K - T) over the upper half of the
    rock in x_range: the 1 s layer is 2 mm deep), iterations per step."""
    import meshio
    t, path = T.series(d, "solid")[-1]
    m = meshio.read(path)
    p, temp = m.points, np.asarray(m.point_data["temperature"])
    lo, hi = x_range
    face = (np.abs(p[:, 1] - FACE) < 1e-12) & (p[:, 0] > lo - 1e-9) & (p[:, 0] < hi + 1e-9)
    conn = np.vstack([b.data for b in m.cells])
    c = p[conn].mean(axis=1)
    stress = np.vstack([np.asarray(b) for b in m.cell_data["stress"]])
    mid = (c[:, 0] > lo) & (c[:, 0] < hi)
    top = mid & (np.abs(c[:, 1] - c[:, 1].max()) < 1e-12)
    x, y = p[conn][:, :, 0], p[conn][:, :, 1]
    area = 0.5 * np.abs((x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(axis=1))
    upper = mid & (c[:, 1] > FACE / 2)
    heat = RHO_C_ROCK * ((T_ROCK - temp[conn].mean(axis=1)) * area)[upper].sum() / (hi - lo)
    steps = T.steps(d)
    return {"t": t, "T": temp[face].mean(), "Tmin": temp[face].min(), "Tmax": temp[face].max(),
            "sxx": stress[top, 0].mean() / 1e6, "heat": heat, "rock_min": temp.min(),
            "it": steps["iterations"].mean()}


def row(label, s, spread=False):
    drop = (s["T"] - T_EXACT) / (T_ROCK - T_EXACT)
    face = f"{s['T']:.2f} ({100 * drop:.1f} %)"
    if spread:
        face += f", {s['Tmin']:.2f}-{s['Tmax']:.2f}"
    print(f"| {label} | {face} | {s['sxx']:.3f} | {s['heat']:.0f} ({s['heat'] / HEAT_EXACT:.2f}) "
          f"| {s['rock_min']:.2f} | {s['it']:.1f} |")


def header(first):
    print(f"| {first} | face T [K] (misfit of the drop) | top cells' sigma_xx [MPa] | heat out [J/m^2] (/ exact) "
          "| rock min T [K] | iterations per step |")
    print("|---|---|---|---|---|---|")


def have_openfoam():
    return subprocess.run(["sh", "-c", "command -v buoyantBoussinesqPimpleFoam"], capture_output=True).returncode == 0


def main(out, studies):
    os.makedirs(out, exist_ok=True)
    strip = (0.0, 0.004)
    if "uniform" in studies:
        print(f"\nUniform fluid cells, t = 1 s (exact: {T_EXACT:.2f} K, {HEAT_EXACT:.0f} J/m^2)\n")
        header("fluid grid")
        d = run(out, "graded", case_text())
        if d:
            row("graded, 0.054 mm at the face (the case)", state(d, strip))
        for cut in (False, True):
            for h in (0.25, 0.5, 1, 2, 5, 10):
                d = run(out, f"{'cut' if cut else 'aligned'}_{h:g}", uniform(h, cut))
                if d:
                    row(f"{h:g} mm, {'face mid-cell' if cut else 'face on a grid line'}", state(d, strip))
        if have_openfoam():
            for cut in (False, True):
                for h in (0.25, 0.5, 1, 2, 5, 10):
                    d = run(out, f"openfoam_{'cut' if cut else 'aligned'}_{h:g}", uniform_openfoam(h, cut))
                    if d:
                        where = "face mid-cell" if cut else "face on a grid line"
                        row(f"OpenFOAM, {h:g} mm, {where}", state(d, strip))
        else:
            print("\n(OpenFOAM not found: its rows skipped)")
    if "shift" in studies:
        print("\nThe grid line at the face moved 1 um outside (+) or inside (-) the rock, t = 1 s\n")
        header("fluid grid")
        for label, name, text in (("graded (the case)", "graded", case_text()),
                                  ("uniform 2 mm", "h2", uniform(2, False))):
            for shift in (1e-6, -1e-6):
                d = run(out, f"shift_{name}_{'p' if shift > 0 else 'm'}", shifted(text, shift))
                if d:
                    row(f"{label}, {shift * 1e6:+.0f} um", state(d, strip))
    if "flowing" in studies:
        print("\nFlowing water, 0.1 m/s mean along the face, t = 1 s, x = 10-290 mm (no exact solution)\n")
        header("fluid grid")
        for name, h, cut in (("flowing_graded", None, False), ("flowing_aligned_1", 1, False),
                             ("flowing_cut_1", 1, True), ("flowing_aligned_2", 2, False),
                             ("flowing_cut_2", 2, True), ("flowing_aligned_5", 5, False),
                             ("flowing_cut_5", 5, True)):
            d = run(out, name, flowing(h, cut))
            if d:
                row(name.replace("flowing_", ""), state(d, (0.01, 0.29)), spread=True)
    if "oblique" in studies:
        print("\nThe rock inside a grid rotated by 0 or 30 degrees, t = 1 s, x = 10-30 mm\n")
        header("fluid grid")
        for h in (5, 2, 1):
            for deg in (0, 30):
                d = run(out, f"oblique_{deg}_h{h}", oblique(h, deg))
                if d:
                    row(f"{h} mm cells, {deg} degrees", state(d, (0.01, 0.03)), spread=True)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2:] or ["uniform", "shift", "flowing", "oblique"])
