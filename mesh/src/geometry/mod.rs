//! Geometry for the transfer: exact intersection of convex cells and a
//! spatial index for candidate pairs.
