//! groot-core: everything GROOT-2 needs that is not a window.
//!
//! The benchmark ([`env`]) and its datasets ([`data`]) live here, and later the model,
//! its training and its evaluation. This crate never depends on a GUI, a windowing
//! system or a recording format: the `groot` application builds those on top.

pub mod atomic;
pub mod baseline;
pub mod data;
pub mod env;
pub mod eval;
pub mod kernels;
pub mod latent;
pub mod model;
pub mod run;
pub mod seed;
pub mod train;
