//! Which episodes of its dataset a run holds out of training: drawn by the dataset's seed,
//! so that every run on one dataset holds out the same ones, and listed in the run's
//! `validation.json`.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use super::HELD_OUT_FILE;
use crate::atomic::write_atomic;
use crate::data::dataset::Dataset;
use crate::data::split::validation_split;

/// Which of a dataset's episodes a run trains on and which it holds out.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeldOut {
    /// The dataset directory, as given to `groot train`.
    pub dataset: String,
    /// Indices the run trains on (not written: empty when read back).
    #[serde(skip)]
    pub training: Vec<usize>,
    /// Indices it never trains on.
    pub validation: Vec<usize>,
}

impl HeldOut {
    /// The seeded split of `dataset` (see `data::split::validation_split`).
    pub fn draw(dataset: &Dataset, count: usize) -> Self {
        Self::draw_from(dataset.dir(), dataset.len(), dataset.manifest().seed, count)
    }

    /// The seeded split of the `episodes` of the dataset in `dir` generated from `seed`.
    pub fn draw_from(dir: &Path, episodes: usize, seed: u64, count: usize) -> Self {
        let (training, validation) = validation_split(episodes, count, seed);
        Self {
            dataset: dir.display().to_string(),
            training,
            validation,
        }
    }

    /// Writes `validation.json` into the run directory.
    pub fn write(&self, run: &Path) -> anyhow::Result<()> {
        write_atomic(&run.join(HELD_OUT_FILE), &serde_json::to_vec_pretty(self)?)
    }

    /// Whether the run trained on episode `index` of `dataset`: known when `dataset` is the
    /// run's own dataset (by directory name) or a slice of it (`groot data slice`), else None.
    pub fn trained_on(&self, dataset: &Dataset, index: usize) -> Option<bool> {
        let own = crate::data::slice::dir_name(Path::new(&self.dataset));
        let original = match &dataset.manifest().source {
            Some(s) if s.dataset == own => *s.episodes.get(index)?,
            None if crate::data::slice::dir_name(dataset.dir()) == own => index,
            _ => return None,
        };
        Some(!self.validation.contains(&original))
    }

    /// The held-out episodes of a run, or None for a run trained before validation existed.
    pub fn read(run: &Path) -> anyhow::Result<Option<Self>> {
        let path = run.join(HELD_OUT_FILE);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        let held: Self = serde_json::from_str(&text)
            .with_context(|| format!("{}: malformed", path.display()))?;
        Ok(Some(held))
    }
}
