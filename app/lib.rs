//! groot: GROOT-2 in Rust. This crate is the application around `groot-core`: the command
//! line, and the pictures people look at (GIFs now; the inspector, headless screenshots and
//! Rerun recordings as they arrive). It never computes a loss.

pub mod cli;
pub mod clip;
pub mod plot;
pub mod progress;
pub mod text;
