//! The subcommands.

pub mod convert;
pub mod decompose;
pub mod inspect;
