// Paper section 4: four idealised fracture asperities (solid mesh, SI units).
// Channel 5 m x 1 m; two facing pairs centred at x = 1.5 m and 3.5 m.
// Our choice (DESIGN §10): trapezoids 0.6 m wide at the base and 0.2 m at
// the top; the bottom ones 0.25 m high, the top ones 0.20 m high.
// Structured quads graded towards every edge: the base (held at 473 K) and
// the wetted faces (cooled by the water) both carry millimetre layers after
// 4 s (2 sqrt(kappa t) = 3.7 mm in the rock). Each trapezoid is four
// transfinite patches meeting at its centre; along each half edge the cells
// grow geometrically from the trapezoid's edge inwards, ratio rx (across the
// width) and ry (across the height). `level` 0.5 / 1 / 2 (coarse / medium /
// fine) scales the cell counts and takes the ratios to the power 1/level, so
// each level splits every cell of the one below in two per direction
// (the same geometric map, refined): medium 16 x 24 cells per asperity,
// first cells 1.4-4.3 mm across the wetted faces, 1.7 mm at the base.
//   gmsh -2 -format msh41 -setnumber level 1 asperities.geo -o asperities_medium.msh
If (!Exists(level))
  level = 1;
EndIf
nx = 16 * level; ny = 24 * level;          // cells across the width / height
rx = 1.6 ^ (1 / level); ry = 1.3 ^ (1 / level);
H = 1.0; hb = 0.25; ht = 0.20; wb = 0.6; wt = 0.2;
centres[] = {1.5, 3.5};
bases[] = {};
surfaces[] = {};
For i In {0 : 3}
  c = centres[i % 2];
  // corners counter-clockwise; edges 0-1 and 2-3 run across the width
  If (i < 2)        // bottom asperity: base is edge 0-1 (y = 0)
    xs[] = {c - wb/2, c + wb/2, c + wt/2, c - wt/2}; ys[] = {0, 0, hb, hb}; base = 0;
  Else              // top asperity: base is edge 2-3 (y = H)
    xs[] = {c - wt/2, c + wt/2, c + wb/2, c - wb/2}; ys[] = {H - ht, H - ht, H, H}; base = 2;
  EndIf
  q = newp;
  For k In {0 : 3}
    Point(q + k) = {xs[k], ys[k], 0};
  EndFor
  For k In {0 : 3}   // edge midpoints m_k on edge k -> k+1
    Point(q + 4 + k) = {(xs[k] + xs[(k + 1) % 4]) / 2, (ys[k] + ys[(k + 1) % 4]) / 2, 0};
  EndFor
  Point(q + 8) = {(xs[0] + xs[1] + xs[2] + xs[3]) / 4, (ys[0] + ys[1] + ys[2] + ys[3]) / 4, 0};
  // half edges, all from the corner to the midpoint (small cells at the corner):
  // a_k: corner k -> m_k, b_k: corner k+1 -> m_k; internal lines m_k -> centre
  l = newl;
  For k In {0 : 3}
    Line(l + k) = {q + k, q + 4 + k};
    Line(l + 4 + k) = {q + (k + 1) % 4, q + 4 + k};
    Line(l + 8 + k) = {q + 4 + k, q + 8};
    If (k % 2 == 0)   // edge across the width; its internal line runs across the height
      Transfinite Curve{l + k, l + 4 + k} = nx / 2 + 1 Using Progression rx;
      Transfinite Curve{l + 8 + k} = ny / 2 + 1 Using Progression ry;
    Else
      Transfinite Curve{l + k, l + 4 + k} = ny / 2 + 1 Using Progression ry;
      Transfinite Curve{l + 8 + k} = nx / 2 + 1 Using Progression rx;
    EndIf
  EndFor
  // patch at corner k: corner -> m_k -> centre -> m_{k-1} -> corner
  For k In {0 : 3}
    km = (k + 3) % 4;
    cl = newll;
    Curve Loop(cl) = {l + k, l + 8 + k, -(l + 8 + km), -(l + 4 + km)};
    s = news; Plane Surface(s) = {cl};
    Transfinite Surface{s}; Recombine Surface{s};
    surfaces[] += {s};
  EndFor
  bases[] += {l + base, l + 4 + base};
EndFor

Physical Curve("base") = {bases[]};       // clamped, on the 473 K walls
Physical Surface("rock") = {surfaces[]};
