//! Training GROOT-2: batches, the objectives, the optimiser, and the resumable loop that
//! writes checkpoints and metrics.jsonl.

pub mod atari;
pub mod batch;
pub mod objective;
pub mod optim;
pub mod run;
pub mod spectrum;
pub mod validate;

pub use atari::AtariCorpus;
pub use batch::{Batch, Corpus, Demonstrations, Segment};
pub use objective::{Terms, r_ratio, terms};
pub use run::{StepMetrics, TrainOptions, train};
pub use validate::{ValidationLine, read_validation};
