//! Looking inside the latent space: the R spectrum per segment (t-SNE of latents comes with
//! the inspector).

pub mod spectrum;

pub use spectrum::{SegmentPoint, spectrum};
