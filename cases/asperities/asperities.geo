// Paper section 4: four idealised fracture asperities (solid mesh, SI units).
// Channel 5 m x 1 m; two facing pairs centred at x = 1.5 m and 3.5 m.
// Our choice (DESIGN §10): trapezoids 0.6 m wide at the base and 0.2 m at
// the top; the bottom ones 0.25 m high, the top ones 0.20 m high.
// Structured quads: nx cells along the base, ny across the height in a
// geometric progression of ratio r from the base (held at 473 K: the heated
// layer is millimetres thick after 4 s, 2 sqrt(kappa t) = 3.7 mm for the rock).
//   gmsh -2 -format msh41 -setnumber nx 6 -setnumber ny 8 -setnumber r 1.5 asperities.geo -o asperities.msh
If (!Exists(nx))
  nx = 6;
EndIf
If (!Exists(ny))
  ny = 8;
EndIf
If (!Exists(r))
  r = 1.5;
EndIf
H = 1.0; hb = 0.25; ht = 0.20; wb = 0.6; wt = 0.2;
centres[] = {1.5, 3.5};
bases[] = {};
For i In {0 : 1}
  c = centres[i];
  // bottom asperity, counter-clockwise
  p = newp;
  Point(p) = {c - wb/2, 0, 0}; Point(p+1) = {c + wb/2, 0, 0};
  Point(p+2) = {c + wt/2, hb, 0}; Point(p+3) = {c - wt/2, hb, 0};
  l = newl;
  Line(l) = {p, p+1}; Line(l+1) = {p+1, p+2}; Line(l+2) = {p+2, p+3}; Line(l+3) = {p+3, p};
  cl = newcl; Curve Loop(cl) = {l, l+1, l+2, l+3};
  s = news; Plane Surface(s) = {cl};
  Transfinite Curve{l, l+2} = nx + 1;
  Transfinite Curve{l+1} = ny + 1 Using Progression r;
  Transfinite Curve{-(l+3)} = ny + 1 Using Progression r;
  Transfinite Surface{s}; Recombine Surface{s};
  bases[] += {l}; surfaces[] += {s};
  // top asperity, counter-clockwise (base on y = H)
  p = newp;
  Point(p) = {c - wt/2, H - ht, 0}; Point(p+1) = {c + wt/2, H - ht, 0};
  Point(p+2) = {c + wb/2, H, 0}; Point(p+3) = {c - wb/2, H, 0};
  l = newl;
  Line(l) = {p, p+1}; Line(l+1) = {p+1, p+2}; Line(l+2) = {p+2, p+3}; Line(l+3) = {p+3, p};
  cl = newcl; Curve Loop(cl) = {l, l+1, l+2, l+3};
  s = news; Plane Surface(s) = {cl};
  Transfinite Curve{l, l+2} = nx + 1;
  Transfinite Curve{-(l+1)} = ny + 1 Using Progression r;
  Transfinite Curve{l+3} = ny + 1 Using Progression r;
  Transfinite Surface{s}; Recombine Surface{s};
  bases[] += {l+2}; surfaces[] += {s};
EndFor

Physical Curve("base") = {bases[]};       // clamped, on the 473 K walls
Physical Surface("rock") = {surfaces[]};
