"""Reading a `coordinator up` run directory: PVD series, VTU fields (meshio),
steps.csv, and line probes on structured fluid grids. The built-in fluid
writes nodal (point) data; the OpenFOAM fluid writes cell data: `sample`
and `line` read either (cell values at the cell centres)."""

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
            hint = (" (an OpenFOAM fluid built before commit 7ee060c writes none: its cell fields "
                    "are in run.mcap; scripts/benchmark.sh exports them with "
                    "`coordinator replay run.mcap --export DIR` and points fluid.pvd there)")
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
        elif key == "flags":
            cols[key] = [v.split(";") if v else [] for v in vals]
        else:
            cols[key] = np.array([float(v) for v in vals])
    return cols


def cell_centres(mesh):
    """Centres (mean of the corner points) of every cell, blocks in order."""
    return np.vstack([mesh.points[b.data].mean(axis=1) for b in mesh.cells])


def sample(mesh, field):
    """(points [n, 3], values): a field's cell values at the cell centres when
    it is cell data (the OpenFOAM fluid: its own unknowns; the point data it
    also writes are a reconstruction), else its nodal values at the points
    (the built-in fluid's unknowns)."""
    if field in mesh.cell_data:
        return cell_centres(mesh), np.concatenate([np.asarray(v) for v in mesh.cell_data[field]])
    if field in mesh.point_data:
        return mesh.points, np.asarray(mesh.point_data[field])
    raise SystemExit(f"no field `{field}` in the output (point data: {sorted(mesh.point_data)}, "
                     f"cell data: {sorted(mesh.cell_data)})")


def is_cell_data(mesh, field):
    return field in mesh.cell_data


def line(mesh, axis, value, field, component=None, tol=None):
    """Values of `field` on the grid line {x_axis = value}, sorted along the
    other axis: (coordinate, values). Nodal data: the fluid's Q2 nodes lie on
    such lines exactly, so no interpolation is involved. Cell data: the
    column (row) of cell centres nearest the line; where the line is a face
    between two columns, the mean of both (linear interpolation to the face)."""
    pts, data = sample(mesh, field)
    span = pts[:, axis].max() - pts[:, axis].min()
    tol = tol if tol is not None else 1e-9 * span
    dist = np.abs(pts[:, axis] - value)
    if is_cell_data(mesh, field):
        sel = dist <= dist.min() + max(tol, 1e-9 * span)
    else:
        sel = dist <= tol
    if not sel.any():
        raise SystemExit(f"no nodes on the line x{axis} = {value}: choose a grid line")
    other = 1 - axis
    vals = data[sel] if component is None else data[sel, component]
    s = pts[sel, other]
    if is_cell_data(mesh, field):
        # Mean over the one or two columns at each position along the line
        # (cells one thick in z have one centre per column already).
        key = np.round(s / max(span, 1e-300), 9)
        uniq, inv = np.unique(key, return_inverse=True)
        s = np.array([s[inv == i].mean() for i in range(len(uniq))])
        vals = np.array([vals[inv == i].mean(axis=0) for i in range(len(uniq))])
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
    """|u| in the plane: nodal, or per cell for cell data (as `sample`)."""
    _, u = sample(mesh, "velocity")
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


def coupling_rows(run_dir):
    """The error tables' shared rows: iterations, convergence, wall time."""
    s = steps(run_dir)
    return [
        ["coupling iterations", int(s["iterations"].sum())],
        ["steps not converged to the tolerance", int((~s["converged"]).sum())],
        ["final relative temperature residual", float(s["residual_temperature_rel"][-1])],
    ], ["run wall time [s]", run_seconds(run_dir)]


def run_label(run_dir):
    """A run's name in comparisons: its directory (builtin_medium, openfoam_medium)."""
    return os.path.basename(os.path.normpath(run_dir))


def write_comparison(path, runs, tables):
    """Several runs' [quantity, value] tables side by side, one column a run."""
    rows = [[q] + [t[i][1] for t in tables] for i, (q, _) in enumerate(tables[0])]
    write_table(path, ["quantity"] + [run_label(r) for r in runs], rows)


def run_seconds(run_dir):
    """Wall time of the run from its logs (the coordinator's summary line)."""
    path = os.path.join(run_dir, "wall_seconds.txt")
    if os.path.isfile(path):
        with open(path) as f:
            return float(f.read().strip())
    return float("nan")
