"""Where a run's slow coupling modes live, from its run.mcap.

    python3 -m pip install mcap numpy      # once
    python3 scripts/analysis/slow_modes.py RUN_DIR [--steps A-B]

In a step's geometric tail (the sweeps after IQN-ILS's plateau, as in
sweep_phases.py) the change of a field from one sweep to the next is, to
leading order, the slowest surviving mode of the fixed point times
rate^sweep. For each recorded field this prints where the last sweep's
change sits: the share of its squared norm on the points (or cell
centres) of each band of signed distance to benchmark 4's wetted rock
faces (negative inside the rock; the rocks' bases on the walls are not
faces), and on the points within 2 cm of a rock's top corners; and the
share of the points in each band, to compare. Where the participant
records a `solid_fraction` (both fluid backends), the same shares over
its water (fraction 0), cut (between 0 and 1) and covered (1) values. The
plateau ends at the first sweep with the velocity's relative residual
below 0.5. Benchmark 4 only (the rock polygons are built in).
"""
import os
import struct
import sys

import numpy as np
from mcap.reader import make_reader

sys.path.insert(0, os.path.dirname(__file__))
from sweep_phases import iteration_residuals, plateau_end  # noqa: E402

# Benchmark 4's rocks (cases/asperities/asperities.geo), counter-clockwise.
ROCKS = [
    [(1.2, 0.0), (1.8, 0.0), (1.6, 0.25), (1.4, 0.25)],
    [(3.2, 0.0), (3.8, 0.0), (3.6, 0.25), (3.4, 0.25)],
    [(1.2, 1.0), (1.4, 0.8), (1.6, 0.8), (1.8, 1.0)],
    [(3.2, 1.0), (3.4, 0.8), (3.6, 0.8), (3.8, 1.0)],
]
TOP_CORNERS = [v for r in ROCKS for v in r if 0.0 < v[1] < 1.0]
# Bands of signed distance, m; the middle one holds the points on a face.
ON_FACE = 1e-4
BANDS = [-np.inf, -0.02, -0.005, -ON_FACE, ON_FACE, 0.005, 0.02, 0.1, np.inf]
FULL_TOL = 1e-6  # solid fractions within this of 0 or 1 count as water or covered
NODES_PER_CELL = {2: 3, 3: 4, 4: 4, 5: 8, 9: 6, 10: 9, 1: 2, 8: 3, 15: 1}


def segment_distance(p, a, b):
    a, b = np.asarray(a), np.asarray(b)
    ab = b - a
    s = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def inside(p, poly):
    x, y = p[:, 0], p[:, 1]
    c = np.zeros(len(p), bool)
    for (ax, ay), (bx, by) in zip(poly, poly[1:] + poly[:1]):
        cross = (ay > y) != (by > y)
        xc = ax + (y - ay) * (bx - ax) / np.where(by != ay, by - ay, 1.0)
        c ^= cross & (x < xc)
    return c


def signed_distance(p):
    d = np.full(len(p), np.inf)
    sign = np.ones(len(p))
    for poly in ROCKS:
        for a, b in zip(poly, poly[1:] + poly[:1]):
            # The bases lie on the walls: not faces the water touches.
            if a[1] == b[1] and a[1] in (0.0, 1.0):
                continue
            d = np.minimum(d, segment_distance(p, a, b))
        sign[inside(p, poly)] = -1.0
    return sign * d


def read_mesh(data):
    """(points [n, 2], cells [list of connectivity arrays], space)."""
    assert data[:8] == b"TFSIMESH"
    off = 16
    (n,) = struct.unpack_from("<I", data, off)
    off += 4
    space = data[off:off + n].decode()
    off += n
    (np_,) = struct.unpack_from("<Q", data, off)
    off += 8
    pts = np.frombuffer(data, "<f8", 3 * np_, off).reshape(-1, 3)[:, :2]
    off += 24 * np_
    (nblocks,) = struct.unpack_from("<I", data, off)
    off += 4
    cells = []
    for _ in range(nblocks):
        kind, nc = struct.unpack_from("<iQ", data, off)
        off += 12
        k = NODES_PER_CELL[kind]
        cells.append(np.frombuffer(data, "<u8", nc * k, off).reshape(nc, k))
        off += 8 * nc * k + 4 * nc
    return pts, cells, space


def main(run, *args):
    steps = None
    if args and args[0] == "--steps":
        a, b = args[1].split("-")
        steps = range(int(a), int(b) + 1)
    meshes, frames, residuals = {}, {}, {}
    with open(f"{run}/run.mcap", "rb") as f:
        for _, channel, msg in make_reader(f).iter_messages():
            t = channel.topic
            if t.startswith("/tfsi/mesh/"):
                meshes[t.split("/")[3]] = read_mesh(msg.data)
            elif t.startswith("/tfsi/fields/"):
                _, _, _, p, field = t.split("/")
                comps, step, it = struct.unpack_from("<IQQ", msg.data, 12)
                if steps is not None and step not in steps:
                    continue
                (n,) = struct.unpack_from("<Q", msg.data, 40)
                v = np.frombuffer(msg.data, "<f8", n, 48).reshape(-1, comps)
                frames.setdefault((p, field), {}).setdefault(step, {})[it] = v
            elif t == "/tfsi/iteration":
                step, r = iteration_residuals(msg.data)
                residuals.setdefault(step, []).append(r)
    where = {}
    for p, (pts, cells, space) in meshes.items():
        if space == "cell" or space.startswith("P0") or space.startswith("Q0"):
            pts = np.vstack([pts[c].mean(axis=1) for c in cells])
        d = signed_distance(pts)
        corner = np.min([np.hypot(pts[:, 0] - x, pts[:, 1] - y) for x, y in TOP_CORNERS], axis=0)
        where[p] = (d, corner < 0.02, space)
    labels = [f"[{BANDS[i]:g}, {BANDS[i + 1]:g})" for i in range(len(BANDS) - 1)]
    labels[BANDS.index(-ON_FACE)] = f"on a face (|d| < {ON_FACE:g})"
    print(f"{run}: signed distance to the rock faces, m (negative inside)")
    for (p, field), by_step in sorted(frames.items()):
        d, near_corner, space = where[p]
        shares, corner_shares, class_shares, class_counts, used = [], [], [], [], 0
        fraction = frames.get((p, "solid_fraction"), {})
        for step, its in sorted(by_step.items()):
            k = plateau_end([x.get("velocity", 0.0) for x in residuals.get(step, [])])
            last = sorted(its)
            if len(last) - k < 3:
                continue
            delta = its[last[-1]] - its[last[-2]]
            e = (delta ** 2).sum(axis=1)
            if e.size != d.size or e.sum() == 0.0:
                continue
            used += 1
            shares.append([e[(d >= lo) & (d < hi)].sum() / e.sum() for lo, hi in zip(BANDS, BANDS[1:])])
            corner_shares.append(e[near_corner].sum() / e.sum())
            if step in fraction:
                f = fraction[step][max(fraction[step])][:, 0]
                classes = [f <= FULL_TOL, (f > FULL_TOL) & (f < 1 - FULL_TOL), f >= 1 - FULL_TOL]
                class_shares.append([e[c].sum() / e.sum() for c in classes])
                class_counts.append([c.mean() for c in classes])
        if not used:
            continue
        share = np.mean(shares, axis=0)
        points = [((d >= lo) & (d < hi)).mean() for lo, hi in zip(BANDS, BANDS[1:])]
        print(f"\n{p} {field} ({space}, {d.size} values; {used} steps with a tail of >= 3 sweeps):")
        print("| distance band | share of the last sweep's change (mean over steps) | share of the values |")
        print("|---|---|---|")
        for lab, s, q in zip(labels, share, points):
            print(f"| {lab} | {s:.3f} | {q:.3f} |")
        print(f"| within 2 cm of a top corner | {np.mean(corner_shares):.3f} | {near_corner.mean():.3f} |")
        if class_shares:
            cs, cc = np.mean(class_shares, axis=0), np.mean(class_counts, axis=0)
            n_cut = int(round(cc[1] * d.size))
            for name, a, b in zip(["water (solid fraction 0)", f"cut (0 < fraction < 1; {n_cut} values)",
                                   "covered (fraction 1)"], cs, cc):
                print(f"| {name} | {a:.3f} | {b:.3f} |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(*sys.argv[1:])
