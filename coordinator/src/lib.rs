//! TFSI coordinator: fixed-point coupling, L2 transfer, launch, MCAP log and replay
pub mod transfer;
pub mod acceleration;
pub mod config;
