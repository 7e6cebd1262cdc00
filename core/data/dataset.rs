//! Reading a dataset back: episodes by index, with their frames, actions and states.

use super::manifest::{EpisodeRecord, FrameStorage, Manifest};
use super::shard::{self, RowShape, Rows};
use super::split::{check_fraction, labeled_flags};
use crate::env::Frame;
use crate::env::tabletop::blocks::Block;
use crate::env::tabletop::physics::SimState;
use crate::env::tabletop::render::Renderer;
use crate::env::tabletop::scene::Scene;

use std::cell::RefCell;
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
    /// Its `length + 1` rows (`rows.frames` is empty when frames are rendered on read).
    pub rows: Rows,
    shape: RowShape,
    /// The blocks to render frames with, when the dataset stores none.
    render: Option<&'static [Block]>,
}

impl Dataset {
    /// Opens `dir`: reads the manifest and checks every shard's header against it (tensor
    /// names, dtypes and shapes, and the file's length), without reading the tensors.
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        // A writer killed between moving the old dataset aside and the new one in leaves the
        // old one complete under its aside name (see `crate::atomic::PendingDir::commit`).
        let aside = crate::atomic::aside(dir);
        let dir = if !dir.exists() && aside.join(super::manifest::MANIFEST).is_file() {
            aside.as_path()
        } else {
            dir
        };
        let manifest = Manifest::load(dir)?;
        let shape = RowShape {
            width: manifest.image.width as usize,
            height: manifest.image.height as usize,
            action_dim: manifest.action.dim,
            state_dim: manifest.state.dim,
            frames: manifest.frames == FrameStorage::Stored,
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
        let render = (!self.shape.frames).then(|| self.manifest.block_set.blocks());
        Ok(Episode {
            record,
            rows,
            shape: self.shape,
            render,
        })
    }
}

impl Episode {
    /// Actions taken (one fewer than the frames).
    pub fn length(&self) -> usize {
        self.record.length
    }

    /// Observation `t`, for `t` in `0..=length`: stored, or rendered from state `t`.
    pub fn frame(&self, t: usize) -> Frame {
        let (width, height) = (self.shape.width as u32, self.shape.height as u32);
        let Some(blocks) = self.render else {
            let n = self.shape.frame_len();
            let rgb = self.rows.frames[t * n..(t + 1) * n].to_vec();
            return Frame::new(width, height, rgb).expect("rows hold whole frames");
        };
        let state = self
            .state(t)
            .expect("states were checked against the manifest");
        render_cached(blocks, width, height, &state)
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

thread_local! {
    /// One renderer per thread and (blocks, size): building one allocates its pixmap and paths.
    static RENDERERS: RefCell<Vec<((usize, u32, u32), Renderer)>> = const { RefCell::new(Vec::new()) };
}

/// Renders `state` exactly as the environment does, reusing this thread's renderer.
fn render_cached(blocks: &'static [Block], width: u32, height: u32, state: &SimState) -> Frame {
    let key = (blocks.as_ptr() as usize, width, height);
    RENDERERS.with_borrow_mut(|cache| {
        let at = match cache.iter().position(|(k, _)| *k == key) {
            Some(at) => at,
            None => {
                let renderer = Renderer::new(blocks, width, height)
                    .expect("the manifest's image size was checked");
                cache.push((key, renderer));
                cache.len() - 1
            }
        };
        cache[at].1.render(&Scene::new(blocks, state))
    })
}
