#!/usr/bin/env python3
"""Writes the hand-made MSH 4.1 ASCII fixtures of mesh/tests/io_gmsh.rs.

Every mesh below is spelled out by hand (nodes, elements, groups); this
script only does the MSH 4.1 bookkeeping (counts, tag ranges, bounding
boxes). The Gmsh-generated fixtures come from the .geo files next to it:

    gmsh -2 -order 2 -format msh41 rect_quad9.geo -o rect_quad9_ascii.msh
    gmsh -2 -order 2 -format msh41 -bin rect_quad9.geo -o rect_quad9_binary.msh

Run from this directory: python3 make_fixtures.py
"""

# Element type ids of MSH 4.1.
POINT, LINE2, TRI3, QUAD4, TET4, PRISM6 = 15, 1, 2, 3, 4, 6


def write_msh(path, entities, node_blocks, element_blocks, names):
    """entities: {dim: [(tag, [physical tags], [bounding entity tags])]}
    node_blocks: [(entity dim, entity tag, [(node tag, (x, y, z))])]
    element_blocks: [(entity dim, entity tag, type, [(element tag, [node tags])])]
    names: [(dim, physical tag, name)]"""
    coords = {t: x for _, _, nodes in node_blocks for t, x in nodes}

    def bbox(dim, tag):
        xs = [x for d, e, nodes in node_blocks if (d, e) == (dim, tag) for _, x in nodes]
        if not xs:
            return [0.0] * 6
        return [min(p[i] for p in xs) for i in range(3)] + [max(p[i] for p in xs) for i in range(3)]

    out = ["$MeshFormat", "4.1 0 8", "$EndMeshFormat"]
    if names:
        out += ["$PhysicalNames", str(len(names))]
        out += [f'{d} {t} "{n}"' for d, t, n in names]
        out += ["$EndPhysicalNames"]
    out += ["$Entities", " ".join(str(len(entities.get(d, []))) for d in range(4))]
    for d in range(4):
        for tag, phys, bounding in entities.get(d, []):
            if d == 0:
                x = coords.get(tag, (0.0, 0.0, 0.0))
                row = [tag, *x, len(phys), *phys]
            else:
                row = [tag, *bbox(d, tag), len(phys), *phys, len(bounding), *bounding]
            out.append(" ".join(map(str, row)))
    out += ["$EndEntities"]
    tags = [t for _, _, nodes in node_blocks for t, _ in nodes]
    out += ["$Nodes", f"{len(node_blocks)} {len(tags)} {min(tags)} {max(tags)}"]
    for d, e, nodes in node_blocks:
        out.append(f"{d} {e} 0 {len(nodes)}")
        out += [str(t) for t, _ in nodes]
        out += [" ".join(repr(float(c)) for c in x) for _, x in nodes]
    out += ["$EndNodes"]
    etags = [t for *_, els in element_blocks for t, _ in els]
    out += ["$Elements", f"{len(element_blocks)} {len(etags)} {min(etags)} {max(etags)}"]
    for d, e, ty, els in element_blocks:
        out.append(f"{d} {e} {ty} {len(els)}")
        out += [" ".join(map(str, [t, *n])) for t, n in els]
    out += ["$EndElements"]
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


# --- Unit square, 4 triangles around the centre node 5 -----------------
#   4 --- 3      curves: 1 bottom (1->2), 2 right (2->3),
#   |  5  |              3 top (3->4), 4 left (4->1)
#   1 --- 2      physical: 1 bottom, 2 right, 3 top, 4 left, 10 fluid,
#                100 corner (a point group, ignored by the reader)
def square(path, triangles, z=0.0):
    write_msh(
        path,
        {
            0: [(1, [100], []), (2, [], []), (3, [], []), (4, [], [])],
            1: [(1, [1], [1, -2]), (2, [2], [2, -3]), (3, [3], [3, -4]), (4, [4], [4, -1])],
            2: [(1, [10], [1, 2, 3, 4])],
        },
        [
            (0, 1, [(1, (0.0, 0.0, 0.0))]),
            (0, 2, [(2, (1.0, 0.0, 0.0))]),
            (0, 3, [(3, (1.0, 1.0, 0.0))]),
            (0, 4, [(4, (0.0, 1.0, 0.0))]),
            (2, 1, [(5, (0.5, 0.5, z))]),
        ],
        [
            (0, 1, POINT, [(1, [1])]),
            (1, 1, LINE2, [(2, [1, 2])]),
            (1, 2, LINE2, [(3, [2, 3])]),
            (1, 3, LINE2, [(4, [3, 4])]),
            (1, 4, LINE2, [(5, [4, 1])]),
            (2, 1, TRI3, [(6 + i, t) for i, t in enumerate(triangles)]),
        ],
        [(0, 100, "corner"), (1, 1, "bottom"), (1, 2, "right"), (1, 3, "top"),
         (1, 4, "left"), (2, 10, "fluid")],
    )


CCW = [[1, 2, 5], [2, 3, 5], [3, 4, 5], [4, 1, 5]]
square("square_tri.msh", CCW)
# The same triangles listed clockwise, as Gmsh does for a clockwise loop.
square("square_tri_cw.msh", [[a, c, b] for a, b, c in CCW])
# One clockwise triangle (element tag 8) among counter-clockwise ones.
square("square_tri_mixed.msh", [CCW[0], CCW[1], [3, 5, 4], CCW[3]])
# Centre node lifted off the plane: not a 2D mesh.
square("square_tri_z.msh", CCW, z=0.25)

# --- Rectangle [0,2]x[0,1]: a quad (solid) beside two triangles (fluid) --
#   6 --- 5 --- 4    surfaces: 1 = quad 1-2-5-6, 2 = triangles 2-3-4, 2-4-5
#   |  1  |  2  |    curves: 1 (1->2), 2 (2->3) bottom; 3 (3->4) outlet;
#   1 --- 2 --- 3            4 (4->5), 5 (5->6) top; 6 (6->1) inlet;
#                            7 (2->5) the solid-fluid interface
# The inlet element runs against its curve (inward normal); the reader
# orients it outward.
# Node tags are dense (1..6) but the blocks list them out of order, which
# MSH 4.1 allows.
write_msh(
    "mixed_tri_quad.msh",
    {
        0: [(i, [], []) for i in range(1, 7)],
        1: [(1, [11], [1, -2]), (2, [11], [2, -3]), (3, [12], [3, -4]), (4, [11], [4, -5]),
            (5, [11], [5, -6]), (6, [13], [6, -1]), (7, [14], [2, -5])],
        2: [(1, [1], [1, 7, 5, 6]), (2, [2], [2, 3, 4, -7])],
    },
    [
        (0, 6, [(6, (0.0, 1.0, 0.0))]),
        (0, 5, [(5, (1.0, 1.0, 0.0))]),
        (0, 4, [(4, (2.0, 1.0, 0.0))]),
        (0, 1, [(1, (0.0, 0.0, 0.0))]),
        (0, 2, [(2, (1.0, 0.0, 0.0))]),
        (0, 3, [(3, (2.0, 0.0, 0.0))]),
    ],
    [
        (1, 1, LINE2, [(1, [1, 2])]),
        (1, 2, LINE2, [(2, [2, 3])]),
        (1, 3, LINE2, [(3, [3, 4])]),
        (1, 4, LINE2, [(4, [4, 5])]),
        (1, 5, LINE2, [(5, [5, 6])]),
        (1, 6, LINE2, [(6, [1, 6])]),  # against its curve: normal points in
        (1, 7, LINE2, [(7, [2, 5])]),
        (2, 1, QUAD4, [(8, [1, 2, 5, 6])]),
        (2, 2, TRI3, [(9, [2, 3, 4]), (10, [2, 4, 5])]),
    ],
    [(1, 11, "walls"), (1, 12, "outlet"), (1, 13, "inlet"), (1, 14, "interface"),
     (2, 1, "solid"), (2, 2, "fluid")],
)

# --- Unit cube, 6 tetrahedra sharing the diagonal 1-7 (Kuhn) ------------
# Corners: tag = 1 + i + 2j + 4k for corner (i, j, k).
def corner(i, j, k):
    return 1 + i + 2 * j + 4 * k


cube_nodes = [(corner(i, j, k), (float(i), float(j), float(k)))
              for k in (0, 1) for j in (0, 1) for i in (0, 1)]
# Walk from (0,0,0) to (1,1,1) along the axes in each order; orientation
# fixed by hand to positive volume.
tets = [
    [corner(0, 0, 0), corner(1, 0, 0), corner(1, 1, 0), corner(1, 1, 1)],  # x y z
    [corner(0, 0, 0), corner(1, 0, 0), corner(1, 1, 1), corner(1, 0, 1)],  # x z y
    [corner(0, 0, 0), corner(0, 1, 0), corner(1, 1, 1), corner(1, 1, 0)],  # y x z
    [corner(0, 0, 0), corner(0, 1, 0), corner(0, 1, 1), corner(1, 1, 1)],  # y z x
    [corner(0, 0, 0), corner(0, 0, 1), corner(1, 0, 1), corner(1, 1, 1)],  # z x y
    [corner(0, 0, 0), corner(0, 0, 1), corner(1, 1, 1), corner(0, 1, 1)],  # z y x
]
box_entities = {
    2: [(1, [21], []), (2, [22], [])],
    3: [(1, [31], [1, 2])],
}
box_elements = [
    # bottom z = 0 listed with inward normals, top z = 1 with outward ones:
    # the reader orients both outward.
    (2, 1, TRI3, [(1, [corner(0, 0, 0), corner(1, 0, 0), corner(1, 1, 0)]),
                  (2, [corner(0, 0, 0), corner(1, 1, 0), corner(0, 1, 0)])]),
    (2, 2, TRI3, [(3, [corner(0, 0, 1), corner(1, 0, 1), corner(1, 1, 1)]),
                  (4, [corner(0, 0, 1), corner(1, 1, 1), corner(0, 1, 1)])]),
    (3, 1, TET4, [(5 + i, t) for i, t in enumerate(tets)]),
]
box_names = [(2, 21, "bottom"), (2, 22, "top"), (3, 31, "solid")]
write_msh("tet_box.msh", box_entities, [(3, 1, cube_nodes)], box_elements, box_names)

# --- A prism (unsupported) in a 3D mesh --------------------------------
write_msh(
    "prism.msh",
    {3: [(1, [1], [])]},
    [(3, 1, [(1, (0.0, 0.0, 0.0)), (2, (1.0, 0.0, 0.0)), (3, (0.0, 1.0, 0.0)),
             (4, (0.0, 0.0, 1.0)), (5, (1.0, 0.0, 1.0)), (6, (0.0, 1.0, 1.0))])],
    [(3, 1, PRISM6, [(1, [1, 2, 3, 4, 5, 6])])],
    [(3, 1, "solid")],
)
