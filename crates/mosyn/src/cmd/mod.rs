//! The subcommands.

pub mod benchmark;
pub mod convert;
pub mod decompose;
pub mod eval;
pub mod inspect;
pub mod predict;
pub mod render;
pub mod report;
pub mod sample;
pub mod train;
