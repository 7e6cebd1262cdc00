//! A Rust mirror of Google's Language Table: eight blocks on a board, pushed by a
//! cylindrical effector that moves in the plane.

pub mod blocks;
pub mod board;
pub mod language;
pub mod physics;
pub mod scene;
pub mod tasks;
