//! Shard files: safetensors holding `frames` (u8, rows x H x W x 3), `actions` (f32, rows x
//! 2), `rewards` (f32, rows) and `states` (f32, rows x state dim).

use anyhow::{Context, bail, ensure};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use std::path::Path;

/// The rows of one shard, in memory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rows {
    /// `rows * height * width * 3` bytes.
    pub frames: Vec<u8>,
    /// `rows * action dim` floats.
    pub actions: Vec<f32>,
    /// `rows` floats.
    pub rewards: Vec<f32>,
    /// `rows * state dim` floats.
    pub states: Vec<f32>,
}

/// Sizes every row has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowShape {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Floats per action.
    pub action_dim: usize,
    /// Floats per state.
    pub state_dim: usize,
}

impl RowShape {
    /// Bytes per frame.
    pub fn frame_len(&self) -> usize {
        self.width * self.height * 3
    }
}

impl Rows {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Appends all of `other`.
    pub fn extend(&mut self, other: Rows) {
        self.frames.extend(other.frames);
        self.actions.extend(other.actions);
        self.rewards.extend(other.rewards);
        self.states.extend(other.states);
    }

    /// Writes the shard to `path` (the caller renames it into place).
    pub fn write(&self, path: &Path, shape: RowShape) -> anyhow::Result<()> {
        let rows = self.len();
        let (actions, rewards, states) = (
            le_bytes(&self.actions),
            le_bytes(&self.rewards),
            le_bytes(&self.states),
        );
        let view = |dtype, dims: Vec<usize>, data| {
            TensorView::new(dtype, dims, data).context("shard tensor does not match its shape")
        };
        let tensors = [
            (
                "frames",
                view(
                    Dtype::U8,
                    vec![rows, shape.height, shape.width, 3],
                    &self.frames,
                )?,
            ),
            (
                "actions",
                view(Dtype::F32, vec![rows, shape.action_dim], &actions)?,
            ),
            ("rewards", view(Dtype::F32, vec![rows], &rewards)?),
            (
                "states",
                view(Dtype::F32, vec![rows, shape.state_dim], &states)?,
            ),
        ];
        safetensors::serialize_to_file(tensors, None, path)
            .with_context(|| format!("{}: cannot write shard", path.display()))
    }

    /// Reads a shard, checking every tensor against `rows` and `shape`.
    pub fn read(path: &Path, rows: usize, shape: RowShape) -> anyhow::Result<Rows> {
        let bytes = std::fs::read(path)
            .with_context(|| format!("{}: cannot read shard", path.display()))?;
        let tensors = SafeTensors::deserialize(&bytes).map_err(|e| {
            anyhow::anyhow!("{}: not a valid safetensors file ({e})", path.display())
        })?;
        let get = |name: &str, dtype: Dtype, dims: &[usize]| -> anyhow::Result<TensorView<'_>> {
            let t = tensors
                .tensor(name)
                .map_err(|_| anyhow::anyhow!("{}: no tensor '{name}'", path.display()))?;
            if t.dtype() != dtype || t.shape() != dims {
                bail!(
                    "{}: tensor '{name}' is {:?} {:?}, the manifest expects {:?} {:?}",
                    path.display(),
                    t.dtype(),
                    t.shape(),
                    dtype,
                    dims
                );
            }
            Ok(t)
        };
        let frames = get("frames", Dtype::U8, &[rows, shape.height, shape.width, 3])?;
        let actions = get("actions", Dtype::F32, &[rows, shape.action_dim])?;
        let rewards = get("rewards", Dtype::F32, &[rows])?;
        let states = get("states", Dtype::F32, &[rows, shape.state_dim])?;
        Ok(Rows {
            frames: frames.data().to_vec(),
            actions: from_le_bytes(actions.data()),
            rewards: from_le_bytes(rewards.data()),
            states: from_le_bytes(states.data()),
        })
    }

    /// Rows `start..start + count` as a new `Rows`.
    pub fn slice(&self, start: usize, count: usize, shape: RowShape) -> anyhow::Result<Rows> {
        ensure!(
            start + count <= self.len(),
            "rows {start}..{} of {}",
            start + count,
            self.len()
        );
        let (f, a, s) = (shape.frame_len(), shape.action_dim, shape.state_dim);
        Ok(Rows {
            frames: self.frames[start * f..(start + count) * f].to_vec(),
            actions: self.actions[start * a..(start + count) * a].to_vec(),
            rewards: self.rewards[start..start + count].to_vec(),
            states: self.states[start * s..(start + count) * s].to_vec(),
        })
    }
}

fn le_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn from_le_bytes(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHAPE: RowShape = RowShape {
        width: 4,
        height: 2,
        action_dim: 2,
        state_dim: 3,
    };

    fn rows(n: usize) -> Rows {
        Rows {
            frames: (0..n * SHAPE.frame_len()).map(|i| i as u8).collect(),
            actions: (0..n * 2).map(|i| i as f32 * 0.5).collect(),
            rewards: (0..n).map(|i| i as f32).collect(),
            states: (0..n * 3).map(|i| -(i as f32)).collect(),
        }
    }

    #[test]
    fn a_written_shard_reads_back_identically() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.safetensors");
        rows(5).write(&path, SHAPE).unwrap();
        assert_eq!(Rows::read(&path, 5, SHAPE).unwrap(), rows(5));
    }

    #[test]
    fn a_shard_whose_shapes_disagree_is_an_error_naming_the_tensor() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.safetensors");
        rows(5).write(&path, SHAPE).unwrap();
        let err = Rows::read(&path, 6, SHAPE).unwrap_err().to_string();
        assert!(
            err.contains("frames") && err.contains("s.safetensors"),
            "{err}"
        );
        let wider = RowShape { width: 8, ..SHAPE };
        assert!(Rows::read(&path, 5, wider).is_err());
    }

    #[test]
    fn a_truncated_shard_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.safetensors");
        rows(5).write(&path, SHAPE).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        for keep in [0, 4, 8, bytes.len() / 2, bytes.len() - 1] {
            std::fs::write(&path, &bytes[..keep]).unwrap();
            let err = Rows::read(&path, 5, SHAPE).unwrap_err().to_string();
            assert!(
                err.contains("not a valid safetensors file"),
                "{keep}: {err}"
            );
        }
    }
}
