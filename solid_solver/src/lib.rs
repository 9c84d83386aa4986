//! Linear thermo-elasticity FEM solver (plane strain 2D, 3D): library and participant binary
