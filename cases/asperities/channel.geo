// Paper section 4: the fluid grid, channel 5 m x 1 m, structured quads.
//
// skin = 1: a tensor grid of blocks, fine at the rocks. The rocks
// stand on x = 1.2-1.8 and 3.2-3.8 m (bottom ones up to y = 0.25 m, top ones
// down from y = 0.8 m); their wetted faces get cells `hskin` wide in both
// directions (columns 1.15-1.85 and 3.15-3.85 m, rows up to y = 0.3 m and
// from y = 0.75 m), so that the fluid's hat functions, through which the
// penalty heat reaches the rock (Q = B^T q), are no wider than a few of the
// rock's surface cells (docs/benchmarks/asperities.md). Away from the rocks
// cells grow geometrically (ratio <= 1.25 per cell) to 10-23 cm along x and
// 4-6 cm in the middle of the channel; at the 473 K walls the first cell is
// the old grid's (7.2 / 2.75 / 1.2 mm coarse / medium / fine), growing to
// hskin. x = 2 m (the profiles) and y = 0.5 m (the gap's velocity line) are
// grid lines.
// skin = 0 (default; the channel_*.msh files): the grid of sessions 2-3,
// nx cells uniform along x, ny per half-height in a geometric progression
// of ratio r towards each wall.
//
// `level` 0.5 / 1 / 2 (coarse / medium / fine) scales every block's cell
// count and takes its ratio to the power 1/(2 level), as asperities.geo
// does: each level splits every cell of the one below in two per direction.
// Counts and ratios below are the coarse level's (hskin = 2.5 cm there,
// 1.25 cm medium, 6.3 mm fine): in each growing block the fewest cells whose
// ratio stays <= 1.25, fitted to start at hskin; wall blocks 7 cells from
// 7.2 mm to hskin. Coarse 105 x 39 = 4095 cells, medium 16380, fine 65520
// (the old grid: 500 / 1000 / 2000).
// skiny = 0 keeps the old grid's rows (ny, r) under the skin grid's columns,
// skinx = 0 the old columns (nx) under its rows: the x-only and y-only
// experiments of docs/benchmarks/asperities.md.
//   gmsh -2 -format msh41 -setnumber skin 1 -setnumber level 1 channel.geo -o skin_medium.msh
//   gmsh -2 -format msh41 -setnumber ny 10 -setnumber r 1.6 channel.geo -o channel_medium.msh
// (the old grid: coarse ny 5, r 2.56; fine ny 20, r 1.2649)
If (!Exists(skin))
  skin = 0;
EndIf
If (!Exists(level))
  level = 1;
EndIf
L = 5.0; H = 1.0;

If (skin == 0)
  If (!Exists(nx))
    nx = 50;
  EndIf
  If (!Exists(ny))
    ny = 10;
  EndIf
  If (!Exists(r))
    r = 1.6;
  EndIf
  Point(1) = {0, 0, 0}; Point(2) = {L, 0, 0}; Point(3) = {L, H/2, 0}; Point(4) = {0, H/2, 0};
  Point(5) = {L, H, 0}; Point(6) = {0, H, 0};
  Line(1) = {1, 2};  // bottom
  Line(2) = {2, 3};  // right, lower half (small cells at y = 0)
  Line(3) = {3, 4};  // middle
  Line(4) = {4, 1};  // left, lower half
  Line(5) = {3, 5};  // right, upper half (small cells at y = H)
  Line(6) = {5, 6};  // top
  Line(7) = {6, 4};  // left, upper half
  Curve Loop(1) = {1, 2, 3, 4}; Plane Surface(1) = {1};
  Curve Loop(2) = {-3, 5, 6, 7}; Plane Surface(2) = {2};
  Transfinite Curve{1, 3, 6} = nx + 1;
  Transfinite Curve{2} = ny + 1 Using Progression r;
  Transfinite Curve{-4} = ny + 1 Using Progression r;
  Transfinite Curve{-5} = ny + 1 Using Progression r;
  Transfinite Curve{7} = ny + 1 Using Progression r;
  Transfinite Surface{1, 2};
  Recombine Surface{1, 2};
  Physical Curve("bottom") = {1};
  Physical Curve("right") = {2, 5};
  Physical Curve("top") = {6};
  Physical Curve("left") = {4, 7};
  Physical Surface("water") = {1, 2};
EndIf

If (skin == 1)
  // Column and row breaks; per block the coarse cell count and the ratio of
  // each cell to the one before it, walking in +x (+y): > 1 grows, < 1 shrinks.
  xb[] = {0, 1.15, 1.85, 2.0, 2.5, 3.15, 3.85, L};
  xn[] = {12, 28, 6, 9, 10, 28, 12};
  xr[] = {1 / 1.22394, 1, 1, 1.19089, 1 / 1.20032, 1, 1.22394};
  ya = 0.10220479;                 // end of the wall progression: 7 cells, 7.2 mm -> 2.5 cm
  yb[] = {0, ya, 0.3, 0.5, 0.75, H - ya, H};
  yn[] = {7, 8, 5, 6, 6, 7};
  yr[] = {1.23056, 1, 1.23691, 1 / 1.20279, 1, 1 / 1.23056};
  If (Exists(skiny))
    If (skiny == 0)
      // Rows of the old grid (skin = 0), for the x-only experiment.
      If (!Exists(ny))
        ny = 5;
      EndIf
      If (!Exists(r))
        r = 2.56;
      EndIf
      yb[] = {0, H / 2, H};
      yn[] = {ny / (2 * level), ny / (2 * level)};
      yr[] = {r ^ (2 * level), (1 / r) ^ (2 * level)};
    EndIf
  EndIf
  If (Exists(skinx))
    If (skinx == 0)
      // Columns of the old grid (skin = 0): nx uniform, for the y-only experiment.
      If (!Exists(nx))
        nx = 50;
      EndIf
      xb[] = {0, L};
      xn[] = {nx / (2 * level)};
      xr[] = {1};
    EndIf
  EndIf
  NX = #xb[] - 1; NY = #yb[] - 1;
  For j In {0 : NY}
    For i In {0 : NX}
      p = newp; Point(p) = {xb[i], yb[j], 0};
      pt[j * (NX + 1) + i] = p;
    EndFor
  EndFor
  For j In {0 : NY}
    For i In {0 : NX - 1}
      l = newl; Line(l) = {pt[j * (NX + 1) + i], pt[j * (NX + 1) + i + 1]};
      hl[j * NX + i] = l;
      Transfinite Curve{l} = Round(xn[i] * 2 * level) + 1 Using Progression xr[i] ^ (1 / (2 * level));
    EndFor
  EndFor
  For j In {0 : NY - 1}
    For i In {0 : NX}
      l = newl; Line(l) = {pt[j * (NX + 1) + i], pt[(j + 1) * (NX + 1) + i]};
      vl[j * (NX + 1) + i] = l;
      Transfinite Curve{l} = Round(yn[j] * 2 * level) + 1 Using Progression yr[j] ^ (1 / (2 * level));
    EndFor
  EndFor
  surfs[] = {};
  For j In {0 : NY - 1}
    For i In {0 : NX - 1}
      c = newll;
      Curve Loop(c) = {hl[j * NX + i], vl[j * (NX + 1) + i + 1], -hl[(j + 1) * NX + i], -vl[j * (NX + 1) + i]};
      s = news; Plane Surface(s) = {c};
      Transfinite Surface{s};
      Recombine Surface{s};
      surfs[] += s;
    EndFor
  EndFor
  bottom[] = {}; top[] = {}; left[] = {}; right[] = {};
  For i In {0 : NX - 1}
    bottom[] += hl[i];
    top[] += hl[NY * NX + i];
  EndFor
  For j In {0 : NY - 1}
    left[] += vl[j * (NX + 1)];
    right[] += vl[j * (NX + 1) + NX];
  EndFor
  Physical Curve("bottom") = {bottom[]};
  Physical Curve("right") = {right[]};
  Physical Curve("top") = {top[]};
  Physical Curve("left") = {left[]};
  Physical Surface("water") = {surfs[]};
EndIf
