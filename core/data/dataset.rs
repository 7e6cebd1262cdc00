//! Reading a dataset back: episodes by index, with their frames, actions and states.

use super::manifest::{EpisodeRecord, Manifest};
use super::shard::{RowShape, Rows};
use super::split::{check_fraction, labeled_flags};
use crate::env::Frame;
use crate::env::tabletop::physics::SimState;
use anyhow::{Context, bail, ensure};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// An opened dataset.
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
    shape: RowShape,
    /// The last shard read, since episodes are usually read in order.
    cached: Mutex<Option<(usize, Arc<Rows>)>>,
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
    /// Opens `dir`: reads the manifest and checks that every shard exists and has the size
    /// the manifest implies.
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
            cached: Mutex::new(None),
        };
        for k in 0..dataset.manifest.shards.len() {
            dataset.check_shard_size(k)?;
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
        let shard = self.shard(record.shard)?;
        let rows = shard.slice(record.offset, record.rows(), self.shape)?;
        Ok(Episode {
            record,
            rows,
            shape: self.shape,
        })
    }

    /// All rows of shard `k`.
    pub fn shard(&self, k: usize) -> anyhow::Result<Arc<Rows>> {
        let mut cached = self
            .cached
            .lock()
            .expect("the shard cache is never poisoned");
        if let Some((at, rows)) = cached.as_ref() {
            if *at == k {
                return Ok(rows.clone());
            }
        }
        let record = &self.manifest.shards[k];
        let rows = Arc::new(Rows::read(
            &self.dir.join(&record.file),
            record.rows,
            self.shape,
        )?);
        *cached = Some((k, rows.clone()));
        Ok(rows)
    }

    /// A shard's length must be its header plus exactly the tensors the manifest implies.
    fn check_shard_size(&self, k: usize) -> anyhow::Result<()> {
        let record = &self.manifest.shards[k];
        let path = self.dir.join(&record.file);
        let mut file = std::fs::File::open(&path)
            .with_context(|| format!("{}: missing shard", path.display()))?;
        let len = file
            .metadata()
            .with_context(|| format!("{}: cannot stat", path.display()))?
            .len();
        let mut header = [0u8; 8];
        if file.read_exact(&mut header).is_err() {
            bail!("{}: truncated shard ({len} bytes)", path.display());
        }
        let s = self.shape;
        let data = record.rows as u64
            * (s.frame_len() as u64 + 4 * (s.action_dim as u64 + 1 + s.state_dim as u64));
        let expected = 8 + u64::from_le_bytes(header) + data;
        ensure!(
            len == expected,
            "{}: {len} bytes, but {} rows of the manifest's shapes need {expected}{}",
            path.display(),
            record.rows,
            if len < expected { " (truncated?)" } else { "" }
        );
        Ok(())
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
