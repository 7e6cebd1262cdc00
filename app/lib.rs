//! groot: GROOT-2 in Rust. This crate is the application around `groot-core`: the command
//! line, and the pictures people look at (GIFs, the inspector, headless screenshots, Rerun
//! recordings). It never computes a loss.

pub mod cli;
pub mod clip;
pub mod compare;
pub mod inspector;
pub mod mp4;
pub mod plot;
pub mod plot_returns;
pub mod profile;
pub mod progress;
pub mod rrd;
pub mod session;
pub mod stream;
pub mod text;
pub mod video;
