// Paper section 4: a fluid grid fitted to the rock faces (triangles, P2/P1).
//
// The fluid grid still covers the rocks (fictitious domain), but the rocks'
// outlines (asperities.geo's trapezoids) are lines of the grid, so no fluid
// cell is cut by a rock face: a node's hat lies either in the water or in
// the rock and its face. cases/rock_face's study measured why that matters:
// the fluid cells a face cuts pin their uncovered water to the rock (2.5-4x
// the heat out on 5-10 mm cells), while a face on a grid line leaves the
// water free and checks within 5-14 % of the exact contact even on 0.5-2 mm
// cells (docs/benchmarks/asperities.md, "The rock face, coupled").
//
// Cells are `hface` at the rock faces, `hwall` at the 473 K walls, growing
// linearly with the distance (rate `growth`) to at most `hmax`.
//   gmsh -2 -format msh41 -setnumber hface 0.002 channel_fitted.geo -o channel_fitted_2mm.msh
If (!Exists(hface))
  hface = 0.002;
EndIf
If (!Exists(hwall))
  hwall = 0.01;
EndIf
If (!Exists(growth))
  growth = 0.4;
EndIf
If (!Exists(hmax))
  hmax = 0.05;
EndIf
L = 5.0; H = 1.0;
hb = 0.25; ht = 0.20; wb = 0.6; wt = 0.2;   // as asperities.geo
centres[] = {1.5, 3.5};

// Corners of the channel and of the rocks' bases, along each wall.
p0 = newp; Point(p0) = {0, 0, 0};
Point(p0 + 1) = {L, 0, 0};
Point(p0 + 2) = {L, H, 0};
Point(p0 + 3) = {0, H, 0};
// Bottom rocks: base b0-b1 on y = 0, top t1-t0 at y = hb.
// Top rocks: base on y = H, bottom face at y = H - ht.
bottom_pts[] = {p0};
top_pts[] = {p0 + 3};
faces[] = {};
rock_loops[] = {};
For i In {0 : 1}
  c = centres[i];
  q = newp;
  Point(q) = {c - wb/2, 0, 0}; Point(q + 1) = {c + wb/2, 0, 0};
  Point(q + 2) = {c + wt/2, hb, 0}; Point(q + 3) = {c - wt/2, hb, 0};
  Point(q + 4) = {c - wb/2, H, 0}; Point(q + 5) = {c + wb/2, H, 0};
  Point(q + 6) = {c + wt/2, H - ht, 0}; Point(q + 7) = {c - wt/2, H - ht, 0};
  bottom_pts[] += {q, q + 1};
  top_pts[] += {q + 4, q + 5};
  l = newl;
  Line(l) = {q + 1, q + 2}; Line(l + 1) = {q + 2, q + 3}; Line(l + 2) = {q + 3, q};
  Line(l + 3) = {q + 4, q + 7}; Line(l + 4) = {q + 7, q + 6}; Line(l + 5) = {q + 6, q + 5};
  faces[] += {l, l + 1, l + 2, l + 3, l + 4, l + 5};
EndFor
bottom_pts[] += {p0 + 1};
top_pts[] += {p0 + 2};

// Walls, split at the rocks' base corners: segments alternate water, rock.
bottom[] = {};
top[] = {};
For k In {0 : 4}
  l = newl; Line(l) = {bottom_pts[k], bottom_pts[k + 1]}; bottom[] += {l};
  l = newl; Line(l) = {top_pts[k + 1], top_pts[k]}; top[] += {l};
EndFor
right = newl; Line(right) = {p0 + 1, p0 + 2};
left = newl; Line(left) = {p0 + 3, p0};

// The water: bottom wall and the bottom rocks' faces, right, top wall and
// the top rocks' faces (right to left), left.
loop[] = {bottom[0], -faces[2], -faces[1], -faces[0], bottom[2], -faces[8], -faces[7], -faces[6], bottom[4],
          right,
          top[4], -faces[11], -faces[10], -faces[9], top[2], -faces[5], -faces[4], -faces[3], top[0],
          left};
cl = newll; Curve Loop(cl) = {loop[]};
water = news; Plane Surface(water) = {cl};
rocks[] = {};
For i In {0 : 1}
  // bottom rock: base, then its faces
  cl = newll; Curve Loop(cl) = {bottom[1 + 2 * i], faces[6 * i], faces[6 * i + 1], faces[6 * i + 2]};
  s = news; Plane Surface(s) = {cl}; rocks[] += {s};
  // top rock: base (top wall, right to left), then its faces
  cl = newll; Curve Loop(cl) = {top[1 + 2 * i], faces[6 * i + 3], faces[6 * i + 4], faces[6 * i + 5]};
  s = news; Plane Surface(s) = {cl}; rocks[] += {s};
EndFor

// Sizes: the smallest of the rock faces' and the walls' linear growths.
Field[1] = Distance; Field[1].CurvesList = {faces[]}; Field[1].Sampling = 2000;
Field[2] = Threshold; Field[2].InField = 1; Field[2].SizeMin = hface; Field[2].SizeMax = hmax;
Field[2].DistMin = 0; Field[2].DistMax = (hmax - hface) / growth;
Field[3] = Distance; Field[3].CurvesList = {bottom[], top[]}; Field[3].Sampling = 5000;
Field[4] = Threshold; Field[4].InField = 3; Field[4].SizeMin = hwall; Field[4].SizeMax = hmax;
Field[4].DistMin = 0; Field[4].DistMax = (hmax - hwall) / growth;
Field[5] = Min; Field[5].FieldsList = {2, 4};
Background Field = 5;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.Algorithm = 6;   // frontal-Delaunay: well-shaped triangles in the graded layers

Physical Curve("bottom") = {bottom[]};
Physical Curve("right") = {right};
Physical Curve("top") = {top[]};
Physical Curve("left") = {left};
Physical Surface("water") = {water, rocks[]};
