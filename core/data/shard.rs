//! Shard files: safetensors holding `frames` (u8, rows x H x W x 3), `actions` (f32, rows x
//! 2), `rewards` (f32, rows) and `states` (f32, rows x state dim). Tabletop shards may leave
//! `frames` out: they are rendered from `states` when read (docs/design.md §4.2).

use anyhow::{Context, bail, ensure};
use safetensors::{Dtype, tensor::TensorView};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// The rows of one shard, in memory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rows {
    /// `rows * height * width * 3` bytes; empty when the shard stores no frames.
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
    /// Whether shards hold a `frames` tensor (otherwise frames are rendered from states).
    pub frames: bool,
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
        let mut tensors = vec![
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
        if shape.frames {
            let dims = vec![rows, shape.height, shape.width, 3];
            tensors.push(("frames", view(Dtype::U8, dims, &self.frames)?));
        }
        safetensors::serialize_to_file(tensors, None, path)
            .with_context(|| format!("{}: cannot write shard", path.display()))
    }

    /// Reads a shard, checking every tensor against `rows` and `shape`.
    pub fn read(path: &Path, rows: usize, shape: RowShape) -> anyhow::Result<Rows> {
        Self::read_range(path, rows, shape, 0, rows)
    }

    /// Reads rows `start..start + count` of a shard holding `rows` rows, touching only
    /// the header and those rows' bytes.
    pub fn read_range(
        path: &Path,
        rows: usize,
        shape: RowShape,
        start: usize,
        count: usize,
    ) -> anyhow::Result<Rows> {
        ensure!(
            start.checked_add(count).is_some_and(|end| end <= rows),
            "{}: rows {start}..+{count} asked of {rows}",
            path.display()
        );
        let mut file = open_regular(path)?;
        let header = Header::read(&mut file, path)?;
        let dims = shape.dims(rows);
        let mut read = |name: &str, row_bytes: usize| -> anyhow::Result<Vec<u8>> {
            let (dtype, at) = (dims[name].0, header.locate(name, path)?);
            header.check(name, dtype, &dims[name].1, path)?;
            // Within the tensor, which Header::check put inside the file: no overflow.
            let mut bytes = vec![0u8; count * row_bytes];
            file.seek(SeekFrom::Start(
                header.data_start + at + (start * row_bytes) as u64,
            ))
            .and_then(|_| file.read_exact(&mut bytes))
            .with_context(|| format!("{}: truncated shard", path.display()))?;
            Ok(bytes)
        };
        let frames = if shape.frames {
            read("frames", shape.frame_len())?
        } else {
            Vec::new()
        };
        let actions = from_le_bytes(&read("actions", 4 * shape.action_dim)?);
        let rewards = from_le_bytes(&read("rewards", 4)?);
        let states = from_le_bytes(&read("states", 4 * shape.state_dim)?);
        Ok(Rows {
            frames,
            actions,
            rewards,
            states,
        })
    }
}

/// Checks a shard's header against `rows` and `shape`, and its length against the header,
/// without reading the tensors.
pub fn check(path: &Path, rows: usize, shape: RowShape) -> anyhow::Result<()> {
    let mut file = open_regular(path)?;
    let header = Header::read(&mut file, path)?;
    for (name, (dtype, dims)) in shape.dims(rows) {
        header.locate(name, path)?;
        header.check(name, dtype, &dims, path)?;
    }
    Ok(())
}

impl RowShape {
    /// Each tensor's dtype and shape for `rows` rows.
    fn dims(&self, rows: usize) -> std::collections::HashMap<&'static str, (Dtype, Vec<usize>)> {
        let mut dims: std::collections::HashMap<_, _> = [
            ("actions", (Dtype::F32, vec![rows, self.action_dim])),
            ("rewards", (Dtype::F32, vec![rows])),
            ("states", (Dtype::F32, vec![rows, self.state_dim])),
        ]
        .into_iter()
        .collect();
        if self.frames {
            dims.insert(
                "frames",
                (Dtype::U8, vec![rows, self.height, self.width, 3]),
            );
        }
        dims
    }
}

/// Opens a shard only if it is a regular file (not a FIFO, device or link, which could block
/// or reach outside the dataset).
pub(crate) fn open_regular(path: &Path) -> anyhow::Result<std::fs::File> {
    let meta = std::fs::symlink_metadata(path)
        .with_context(|| format!("{}: missing shard", path.display()))?;
    ensure!(
        meta.file_type().is_file(),
        "{}: not a regular file",
        path.display()
    );
    std::fs::File::open(path).with_context(|| format!("{}: cannot open shard", path.display()))
}

/// A safetensors header, read without the tensors.
pub(crate) struct Header {
    /// Offset of the data section in the file.
    pub(crate) data_start: u64,
    tensors: std::collections::HashMap<String, HeaderEntry>,
}

#[derive(serde::Deserialize)]
struct HeaderEntry {
    dtype: Dtype,
    shape: Vec<usize>,
    data_offsets: (u64, u64),
}

impl Header {
    pub(crate) fn read(file: &mut std::fs::File, path: &Path) -> anyhow::Result<Self> {
        let invalid =
            |why: &str| anyhow::anyhow!("{}: not a valid safetensors file ({why})", path.display());
        let len = file
            .metadata()
            .with_context(|| format!("{}: cannot stat", path.display()))?
            .len();
        let mut n = [0u8; 8];
        file.read_exact(&mut n).map_err(|_| invalid("no header"))?;
        let n = u64::from_le_bytes(n);
        ensure!(
            n <= 100_000_000 && 8 + n <= len,
            invalid("header longer than the file")
        );
        let mut text = vec![0u8; n as usize];
        file.read_exact(&mut text)
            .map_err(|_| invalid("truncated header"))?;
        let mut entries: std::collections::HashMap<String, serde_json::Value> =
            serde_json::from_slice(&text).map_err(|_| invalid("malformed header"))?;
        entries.remove("__metadata__");
        let tensors: std::collections::HashMap<String, HeaderEntry> = entries
            .into_iter()
            .map(|(k, v)| {
                Ok((
                    k,
                    serde_json::from_value(v).map_err(|_| invalid("malformed header"))?,
                ))
            })
            .collect::<anyhow::Result<_>>()?;
        let data = len - 8 - n;
        for (name, t) in &tensors {
            let (begin, end) = t.data_offsets;
            ensure!(
                begin <= end,
                "{}: not a valid safetensors file (tensor '{name}' lies outside the data)",
                path.display()
            );
            ensure!(
                end <= data,
                "{}: not a valid safetensors file (truncated shard: {len} bytes, tensor '{name}' needs {})",
                path.display(),
                (8 + n).saturating_add(end)
            );
        }
        let end = tensors
            .values()
            .map(|t| t.data_offsets.1)
            .max()
            .unwrap_or(0);
        ensure!(
            8 + n + end == len,
            "{}: not a valid safetensors file (truncated shard: {len} bytes, the header needs {})",
            path.display(),
            8 + n + end
        );
        Ok(Self {
            data_start: 8 + n,
            tensors,
        })
    }

    /// The shape tensor `name` declares.
    pub(crate) fn shape(&self, name: &str, path: &Path) -> anyhow::Result<Vec<usize>> {
        self.tensors
            .get(name)
            .map(|t| t.shape.clone())
            .ok_or_else(|| anyhow::anyhow!("{}: no tensor '{name}'", path.display()))
    }

    pub(crate) fn locate(&self, name: &str, path: &Path) -> anyhow::Result<u64> {
        self.tensors
            .get(name)
            .map(|t| t.data_offsets.0)
            .ok_or_else(|| anyhow::anyhow!("{}: no tensor '{name}'", path.display()))
    }

    pub(crate) fn check(
        &self,
        name: &str,
        dtype: Dtype,
        dims: &[usize],
        path: &Path,
    ) -> anyhow::Result<()> {
        let t = self
            .tensors
            .get(name)
            .ok_or_else(|| anyhow::anyhow!("{}: no tensor '{name}'", path.display()))?;
        if t.dtype != dtype || t.shape != dims {
            bail!(
                "{}: tensor '{name}' is {:?} {:?}, the manifest expects {:?} {:?}",
                path.display(),
                t.dtype,
                t.shape,
                dtype,
                dims
            );
        }
        let bytes = dims
            .iter()
            .try_fold(dtype.bitsize() / 8, |acc, &d| acc.checked_mul(d));
        ensure!(
            bytes.is_some_and(|b| t.data_offsets.1 - t.data_offsets.0 == b as u64),
            "{}: tensor '{name}' has the wrong byte count",
            path.display()
        );
        Ok(())
    }
}

pub(crate) fn le_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

pub(crate) fn from_le_bytes(bytes: &[u8]) -> Vec<f32> {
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
        frames: true,
    };

    fn slice(rows: &Rows, start: usize, count: usize) -> Rows {
        let (f, a, s) = (SHAPE.frame_len(), SHAPE.action_dim, SHAPE.state_dim);
        Rows {
            frames: rows.frames[start * f..(start + count) * f].to_vec(),
            actions: rows.actions[start * a..(start + count) * a].to_vec(),
            rewards: rows.rewards[start..start + count].to_vec(),
            states: rows.states[start * s..(start + count) * s].to_vec(),
        }
    }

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
    fn a_range_reads_the_same_rows_as_slicing_the_whole_shard() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.safetensors");
        rows(7).write(&path, SHAPE).unwrap();
        let whole = Rows::read(&path, 7, SHAPE).unwrap();
        for (start, count) in [(0, 7), (2, 3), (6, 1), (3, 0)] {
            let range = Rows::read_range(&path, 7, SHAPE, start, count).unwrap();
            assert_eq!(range, slice(&whole, start, count), "{start} {count}");
        }
        assert!(Rows::read_range(&path, 7, SHAPE, 5, 3).is_err());
        let err = Rows::read_range(&path, 8, SHAPE, 0, 1)
            .unwrap_err()
            .to_string();
        assert!(err.contains("'frames'"), "{err}");
    }

    #[test]
    fn a_shard_without_frames_reads_back_its_other_tensors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.safetensors");
        let shape = RowShape {
            frames: false,
            ..SHAPE
        };
        rows(4).write(&path, shape).unwrap();
        let back = Rows::read(&path, 4, shape).unwrap();
        assert!(back.frames.is_empty());
        assert_eq!(back.states, rows(4).states);
        assert_eq!(back.actions, rows(4).actions);
        let err = Rows::read(&path, 4, SHAPE).unwrap_err().to_string();
        assert!(err.contains("no tensor 'frames'"), "{err}");
    }

    /// A safetensors file with `header` (JSON) and `data` bytes.
    fn crafted(path: &Path, header: &str, data: usize) {
        let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
        bytes.extend(header.as_bytes());
        bytes.extend(vec![0u8; data]);
        std::fs::write(path, bytes).unwrap();
    }

    #[test]
    fn a_shape_whose_byte_count_wraps_or_a_tensor_outside_the_data_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.safetensors");
        let shape = RowShape {
            width: 2147483648,
            height: 2147483648,
            action_dim: 2,
            state_dim: 3,
            frames: true,
        };
        let h = r#"{"frames":{"dtype":"U8","shape":[4,2147483648,2147483648,3],"data_offsets":[0,0]},"actions":{"dtype":"F32","shape":[4,2],"data_offsets":[0,32]},"rewards":{"dtype":"F32","shape":[4],"data_offsets":[32,48]},"states":{"dtype":"F32","shape":[4,3],"data_offsets":[48,96]}}"#;
        crafted(&path, h, 96);
        let err = Rows::read(&path, 4, shape).unwrap_err().to_string();
        assert!(err.contains("wrong byte count"), "{err}");
        let backwards = h.replace("[32,48]", "[48,32]");
        crafted(&path, &backwards, 96);
        let err = check(&path, 4, SHAPE).unwrap_err().to_string();
        assert!(err.contains("outside the data"), "{err}");
    }

    #[test]
    fn a_shard_that_is_not_a_regular_file_is_refused_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo.safetensors");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.map(|s| s.success()).unwrap_or(false) {
            let err = check(&fifo, 1, SHAPE).unwrap_err().to_string();
            assert!(err.contains("not a regular file"), "{err}");
        }
        let err = check(Path::new("/dev/zero"), 1, SHAPE)
            .unwrap_err()
            .to_string();
        assert!(err.contains("not a regular file"), "{err}");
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
