//! Looking inside the latent space: latents of dataset videos and their instructions, their
//! t-SNE and the retrieval between them. The R spectrum per segment is scored in
//! `train::spectrum`, which held-out validation shares.

mod barnes_hut;
pub mod embed;
pub mod neighbours;
pub mod tsne;

pub use embed::{LatentPoint, embed_dataset};
pub use neighbours::{knn_preservation, ten_clusters};
pub use tsne::{TsneOptions, tsne};
