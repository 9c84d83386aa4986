// Paper benchmark 3.3: the two facing asperities (solid mesh, SI units).
// Each is 0.2 cm wide and 0.03 cm high at x = 0.3..0.5 cm, one on the
// channel's bottom (y = 0) and one on its top (y = H = 0.1 cm).
// Structured quads: nx cells along x, ny across the height.
//   gmsh -2 -format msh41 -setnumber nx 40 -setnumber ny 6 asperities.geo -o asperities.msh
If (!Exists(nx))
  nx = 40;
EndIf
If (!Exists(ny))
  ny = 6;
EndIf
H = 1e-3; h = 3e-4; x0 = 3e-3; x1 = 5e-3;

// bottom asperity, counter-clockwise
Point(1) = {x0, 0, 0}; Point(2) = {x1, 0, 0}; Point(3) = {x1, h, 0}; Point(4) = {x0, h, 0};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4}; Plane Surface(1) = {1};
// top asperity
Point(5) = {x0, H - h, 0}; Point(6) = {x1, H - h, 0}; Point(7) = {x1, H, 0}; Point(8) = {x0, H, 0};
Line(5) = {5, 6}; Line(6) = {6, 7}; Line(7) = {7, 8}; Line(8) = {8, 5};
Curve Loop(2) = {5, 6, 7, 8}; Plane Surface(2) = {2};

Transfinite Curve{1, 3, 5, 7} = nx + 1;
Transfinite Curve{2, 4, 6, 8} = ny + 1;
Transfinite Surface{1, 2};
Recombine Surface{1, 2};

Physical Curve("base") = {1, 7};          // clamped, held at 300 K
Physical Curve("wetted") = {2, 3, 4, 5, 6, 8};
Physical Surface("rock") = {1, 2};
