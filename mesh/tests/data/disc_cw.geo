// A disc of radius 0.5 m whose boundary loop runs clockwise, so Gmsh
// writes clockwise triangles (the reader reorders them).
//   gmsh -2 -format msh41 disc_cw.geo -o disc_cw.msh
SetFactory("Built-in");
Point(1) = {0, 0, 0, 0.2};
Point(2) = {0.5, 0, 0, 0.2};
Point(3) = {0, 0.5, 0, 0.2};
Point(4) = {-0.5, 0, 0, 0.2};
Point(5) = {0, -0.5, 0, 0.2};
Circle(1) = {2, 1, 3};
Circle(2) = {3, 1, 4};
Circle(3) = {4, 1, 5};
Circle(4) = {5, 1, 2};
Curve Loop(1) = {-4, -3, -2, -1};
Plane Surface(1) = {1};
Physical Curve("rim", 1) = {1, 2, 3, 4};
Physical Surface("disc", 2) = {1};
