"""Reading a `coordinator up` run directory: PVD series, VTU fields (meshio),
steps.csv, and nodal line probes on structured fluid grids."""

import csv
import os
import xml.etree.ElementTree as ET

import meshio
import numpy as np


def series(run_dir, participant):
    """[(time, path)] of the participant's PVD collection, sorted by time."""
    pvd = os.path.join(run_dir, f"{participant}.pvd")
    if not os.path.isfile(pvd):
        hint = ""
        if participant == "fluid" and os.path.isfile(os.path.join(run_dir, "run.mcap")):
            hint = (" (an OpenFOAM fluid writes no fluid.pvd: its cell fields are in run.mcap, "
                    "`coordinator replay run.mcap --export DIR`; these scripts do not read that yet)")
        raise SystemExit(f"{pvd}: missing; run the benchmark first (scripts/benchmark.sh){hint}")
    root = ET.parse(pvd).getroot()
    out = []
    for ds in root.iter("DataSet"):
        out.append((float(ds.get("timestep")), os.path.join(run_dir, ds.get("file"))))
    return sorted(out)


def at_time(run_dir, participant, t, tol=1e-6):
    """The mesh written at time t (within tol), or an error naming what exists."""
    for time, path in series(run_dir, participant):
        if abs(time - t) <= tol * max(1.0, abs(t)):
            return meshio.read(path)
    times = [s[0] for s in series(run_dir, participant)]
    raise SystemExit(f"{run_dir}: no {participant} output at t = {t} (written: {times})")


def last(run_dir, participant):
    time, path = series(run_dir, participant)[-1]
    return time, meshio.read(path)


def steps(run_dir):
    """steps.csv as a dict of numpy columns."""
    path = os.path.join(run_dir, "steps.csv")
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no accepted steps")
    cols = {}
    for key in rows[0]:
        vals = [r[key] for r in rows]
        if key == "converged":
            cols[key] = np.array([v == "true" for v in vals])
        else:
            cols[key] = np.array([float(v) for v in vals])
    return cols


def line(mesh, axis, value, field, component=None, tol=None):
    """Nodal values of `field` on the grid line {x_axis = value}, sorted along
    the other axis: (coordinate, values). The fluid's Q2 nodes lie on such
    lines exactly, so no interpolation is involved."""
    pts = mesh.points
    span = pts[:, axis].max() - pts[:, axis].min()
    tol = tol if tol is not None else 1e-9 * span
    sel = np.abs(pts[:, axis] - value) <= tol
    if not sel.any():
        raise SystemExit(f"no nodes on the line x{axis} = {value}: choose a grid line")
    other = 1 - axis
    data = np.asarray(mesh.point_data[field])
    vals = data[sel] if component is None else data[sel, component]
    s = pts[sel, other]
    order = np.argsort(s)
    return s[order], vals[order]


def linear_cells(mesh):
    """Triangles for plotting: Quad9/quad cells split on their corners."""
    tris = []
    for block in mesh.cells:
        c = block.data
        if block.type in ("quad", "quad9"):
            tris.append(c[:, [0, 1, 2]])
            tris.append(c[:, [0, 2, 3]])
        elif block.type in ("triangle", "triangle6"):
            tris.append(c[:, :3])
    return np.vstack(tris)


def speed(mesh):
    u = np.asarray(mesh.point_data["velocity"])
    return np.hypot(u[:, 0], u[:, 1])


def write_table(path, header, rows):
    """A markdown table (path.md) and the same as CSV (path.csv)."""
    with open(path + ".csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    with open(path + ".md", "w") as f:
        f.write("| " + " | ".join(header) + " |\n")
        f.write("|" + "---|" * len(header) + "\n")
        for r in rows:
            f.write("| " + " | ".join(fmt(v) for v in r) + " |\n")


def fmt(v):
    if isinstance(v, float):
        if v == 0.0:
            return "0"
        if abs(v) >= 1e4 or abs(v) < 1e-3:
            return f"{v:.3e}"
        return f"{v:.5g}"
    return str(v)


def run_seconds(run_dir):
    """Wall time of the run from its logs (the coordinator's summary line)."""
    path = os.path.join(run_dir, "wall_seconds.txt")
    if os.path.isfile(path):
        with open(path) as f:
            return float(f.read().strip())
    return float("nan")
