//! Looking inside the latent space: latents of dataset videos and their instructions, their
//! t-SNE, and the R spectrum per segment.

mod barnes_hut;
pub mod embed;
pub mod neighbours;
pub mod spectrum;
pub mod tsne;

pub use embed::{LatentPoint, embed_dataset};
pub use neighbours::{knn_preservation, ten_clusters};
pub use spectrum::{Coverage, SegmentPoint, SpectrumSummary, spectrum};
pub use tsne::{TsneOptions, tsne};
