//! Built-in incompressible Navier-Stokes and energy solver with fictitious-domain penalty: library and participant binary
