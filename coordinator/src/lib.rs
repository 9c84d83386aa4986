//! `tfsi-coordinator`: the coupling of a thermo-elastic solid and a fluid by
//! the fictitious-domain method (DESIGN §3-§9).
//!
//! - [`config`]: the case file (tfsi.toml);
//! - [`transfer`]: the L2 (mortar) transfer between non-matching meshes;
//! - [`acceleration`]: constant, Aitken and IQN-ILS fixed-point acceleration;
//! - [`coupling`]: the staggered fixed-point loop over participants;
//! - [`run`], [`launch`], [`check`]: `coordinator up` and `check`;
//! - [`record`]: the MCAP record, steps.csv and replay;
//! - [`redrive`]: re-driving one participant from a record.

pub mod acceleration;
pub mod check;
pub mod config;
pub mod coupling;
pub mod launch;
pub mod openfoam;
pub mod record;
pub mod redrive;
pub mod run;
pub mod transfer;
