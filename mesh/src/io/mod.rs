//! Mesh input and output: Gmsh MSH 4.1 in, VTU/PVD out.
