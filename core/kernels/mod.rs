//! CPU kernels that make training on two cores as fast as PyTorch: burn backend extensions
//! on Flex for the conv stem (im2col and one matmul, forward and backward) and layer norm
//! (one parallel pass each way), and AdamW with the global gradient-norm clip folded into
//! one pass over each parameter. On any other backend, or under [`conv::with_plain_burn`],
//! the model runs burn's own ops; the exactness tests compare the two.

pub mod adamw;
pub mod conv;
pub mod norm;

pub use adamw::AdamW;
