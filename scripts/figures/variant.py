"""Write a resolution variant of a case file: every structured `cells = [..]`
scaled, and the OpenFOAM grid's `NX = n` / `NY = n` / `NZ = n` parameters
(an odd count stays odd: a row of cell centres that lies on an interface,
as in foam_cases/couette, stays on it), `*_medium.msh` meshes swapped for
the resolution's file, and for transient cases dt and write_every scaled so
the same times are written.
Mesh file paths become absolute (the variant lives in the run directory).

    python3 scripts/figures/variant.py CASE.toml coarse|medium|fine OUT.toml [--keep-dt]

--keep-dt leaves dt and write_every alone (steady cases; studies in space only).
"""

import os
import re
import sys

FACTOR = {"coarse": 0.5, "medium": 1.0, "fine": 2.0}


def main(case, resolution, out, *flags):
    if resolution not in FACTOR:
        raise SystemExit(f"resolution must be coarse, medium or fine, got `{resolution}`")
    f = FACTOR[resolution]
    keep_dt = "--keep-dt" in flags
    case_dir = os.path.dirname(os.path.abspath(case))
    text = open(case).read()

    def cells(m):
        vals = [int(v) for v in m.group(1).split(",")]
        scaled = [max(1, round(v * f)) for v in vals]
        return "cells = [" + ", ".join(str(v) for v in scaled) + "]"

    text = re.sub(r"cells = \[([0-9, ]+)\]", cells, text)

    # OpenFOAM grids are sized by [fluid.parameters] NX, NY (cell counts).
    def foam_cells(m):
        n = int(m.group(2))
        scaled = round((n - 1) * f) + 1 if n % 2 == 1 else max(1, round(n * f))
        return f"{m.group(1)}{scaled}"

    text = re.sub(r"^(N[XYZ] = )([0-9]+)", foam_cells, text, flags=re.M)

    def mesh_file(m):
        name = m.group(1).replace("_medium.msh", f"_{resolution}.msh")
        path = os.path.join(case_dir, name)
        if not os.path.isfile(path):
            raise SystemExit(f"{path}: no mesh for resolution `{resolution}`")
        return f'file = "{path}"'

    text = re.sub(r'file = "([^"]+)"', mesh_file, text)
    if not keep_dt:
        def dt(m):
            return f"dt = {float(m.group(1)) / f!r}"

        text = re.sub(r"^dt = ([0-9.eE+-]+)", dt, text, flags=re.M)

        def every(m):
            return f"write_every = {max(1, round(int(m.group(1)) * f))}"

        text = re.sub(r"^write_every = ([0-9]+)", every, text, flags=re.M)
    text = re.sub(r'^output = "[^"]*"\n', "", text, flags=re.M)
    with open(out, "w") as fh:
        fh.write(f"# {resolution} variant of {os.path.abspath(case)} (scripts/figures/variant.py)\n")
        fh.write(text)


if __name__ == "__main__":
    main(*sys.argv[1:])
