//! Reading a dataset back: episodes by index, with their frames, actions and states.

use super::manifest::{EpisodeRecord, Manifest};
use super::shard::{self, RowShape, Rows};
use super::split::{check_fraction, labeled_flags};
use crate::env::Frame;
use crate::env::tabletop::physics::SimState;

use std::path::{Path, PathBuf};

/// An opened dataset.
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
    shape: RowShape,
}

/// One episode in memory.
#[derive(Clone, Debug)]
pub struct Episode {
    /// Its manifest record.
    pub record: EpisodeRecord,
    /// Its `length + 1` rows.
    pub rows: Rows,
    shape: RowShape,
}

impl Dataset {
    /// Opens `dir`: reads the manifest and checks every shard's header against it (tensor
    /// names, dtypes and shapes, and the file's length), without reading the tensors.
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        let manifest = Manifest::load(dir)?;
        let shape = RowShape {
            width: manifest.image.width as usize,
            height: manifest.image.height as usize,
            action_dim: manifest.action.dim,
            state_dim: manifest.state.dim,
        };
        let dataset = Self {
            dir: dir.to_path_buf(),
            manifest,
            shape,
        };
        for shard in &dataset.manifest.shards {
            shard::check(&dataset.dir.join(&shard.file), shard.rows, shape)?;
        }
        Ok(dataset)
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Row sizes.
    pub fn shape(&self) -> RowShape {
        self.shape
    }

    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.manifest.episodes.len()
    }

    /// Whether it has no episodes.
    pub fn is_empty(&self) -> bool {
        self.manifest.episodes.is_empty()
    }

    /// Re-draws the `labeled` flags for another label fraction (nothing is written).
    pub fn with_label_fraction(mut self, fraction: f64) -> anyhow::Result<Self> {
        check_fraction(fraction)?;
        let episodes = &mut self.manifest.episodes;
        let ranks: Vec<_> = episodes.iter().map(|e| e.label_rank).collect();
        for (e, labeled) in episodes.iter_mut().zip(labeled_flags(&ranks, fraction)) {
            e.labeled = labeled;
        }
        self.manifest.label_fraction = fraction;
        Ok(self)
    }

    /// Episode `index`, read from its shard.
    pub fn episode(&self, index: usize) -> anyhow::Result<Episode> {
        let record = self
            .manifest
            .episodes
            .get(index)
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "{}: no episode {index} (it has {})",
                    self.dir.display(),
                    self.len()
                )
            })?
            .clone();
        let shard = &self.manifest.shards[record.shard];
        let path = self.dir.join(&shard.file);
        let rows = Rows::read_range(&path, shard.rows, self.shape, record.offset, record.rows())?;
        Ok(Episode {
            record,
            rows,
            shape: self.shape,
        })
    }
}

impl Episode {
    /// Actions taken (one fewer than the frames).
    pub fn length(&self) -> usize {
        self.record.length
    }

    /// Observation `t`, for `t` in `0..=length`.
    pub fn frame(&self, t: usize) -> Frame {
        let n = self.shape.frame_len();
        let rgb = self.rows.frames[t * n..(t + 1) * n].to_vec();
        Frame::new(self.shape.width as u32, self.shape.height as u32, rgb)
            .expect("rows hold whole frames")
    }

    /// Action `t`, for `t` in `0..length`.
    pub fn action(&self, t: usize) -> [f32; 2] {
        let a = &self.rows.actions[t * 2..t * 2 + 2];
        [a[0], a[1]]
    }

    /// The simulator state observation `t` was rendered from.
    pub fn state(&self, t: usize) -> anyhow::Result<SimState> {
        let d = self.shape.state_dim;
        SimState::from_flat(&self.rows.states[t * d..(t + 1) * d])
    }
}
