// A 2 m x 1 m plate meshed with second-order quads (Quad9), with named
// sides. Regenerate the fixtures with (see make_fixtures.py):
//   gmsh -2 -order 2 -format msh41 rect_quad9.geo -o rect_quad9_ascii.msh
//   gmsh -2 -order 2 -format msh41 -bin rect_quad9.geo -o rect_quad9_binary.msh
Point(1) = {0, 0, 0, 0.5};
Point(2) = {2, 0, 0, 0.5};
Point(3) = {2, 1, 0, 0.5};
Point(4) = {0, 1, 0, 0.5};
Line(1) = {1, 2};
Line(2) = {2, 3};
Line(3) = {3, 4};
Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
Recombine Surface {1};
Mesh.SecondOrderIncomplete = 0;
Physical Curve("bottom", 1) = {1};
Physical Curve("right", 2) = {2};
Physical Curve("top", 3) = {3};
Physical Curve("left", 4) = {4};
Physical Surface("plate", 7) = {1};
