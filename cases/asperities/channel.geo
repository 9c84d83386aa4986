// Paper section 4: the fluid grid, channel 5 m x 1 m, structured quads graded
// towards the 473 K walls (the heated wall layer is millimetres thick after
// 4 s: 2 sqrt(kappa t) = 1.5 mm for water). nx uniform cells along x; 2 ny
// across, ny per half-height in a geometric progression of ratio r.
//   gmsh -2 -format msh41 -setnumber ny 10 -setnumber r 1.6 channel.geo -o channel.msh
If (!Exists(nx))
  nx = 50;
EndIf
If (!Exists(ny))
  ny = 10;
EndIf
If (!Exists(r))
  r = 1.6;
EndIf
L = 5.0; H = 1.0;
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
