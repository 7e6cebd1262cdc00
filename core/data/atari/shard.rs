//! Atari shards: deflated grayscale frames, actions and rewards, one row per observation.

use super::FRAME_BYTES;
use crate::data::shard::{Header, open_regular};
use anyhow::{Context, ensure};
use flate2::Compression;
use flate2::read::DeflateDecoder;
use flate2::write::DeflateEncoder;
use safetensors::{Dtype, tensor::TensorView};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

/// Rows of one or more episodes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AtariRows {
    /// Each row's frame, deflated.
    pub frames: Vec<Vec<u8>>,
    /// Each row's action index (0 on an episode's last row).
    pub actions: Vec<u8>,
    /// Each row's reward.
    pub rewards: Vec<f32>,
}

impl AtariRows {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Appends one row: an 84 x 84 grayscale frame, the action taken on it, its reward.
    pub fn push(&mut self, gray: &[u8], action: u8, reward: f32) -> anyhow::Result<()> {
        ensure!(
            gray.len() == FRAME_BYTES,
            "a frame of {} bytes, expected {FRAME_BYTES}",
            gray.len()
        );
        let mut encoder = DeflateEncoder::new(Vec::new(), Compression::new(6));
        encoder.write_all(gray)?;
        self.frames.push(encoder.finish()?);
        self.actions.push(action);
        self.rewards.push(reward);
        Ok(())
    }

    /// Appends another's rows.
    pub fn extend(&mut self, other: AtariRows) {
        self.frames.extend(other.frames);
        self.actions.extend(other.actions);
        self.rewards.extend(other.rewards);
    }

    /// Row `t`'s frame, inflated and checked to be exactly one frame.
    pub fn frame(&self, t: usize) -> anyhow::Result<Vec<u8>> {
        let stream = self
            .frames
            .get(t)
            .with_context(|| format!("no row {t} of {}", self.len()))?;
        let mut gray = Vec::with_capacity(FRAME_BYTES);
        DeflateDecoder::new(stream.as_slice())
            .take(FRAME_BYTES as u64 + 1)
            .read_to_end(&mut gray)
            .with_context(|| format!("row {t}: a corrupt frame"))?;
        ensure!(
            gray.len() == FRAME_BYTES,
            "row {t}: a frame of {} bytes inflated, expected {FRAME_BYTES}",
            gray.len()
        );
        Ok(gray)
    }

    /// Compressed bytes of all frames.
    pub fn frame_bytes(&self) -> usize {
        self.frames.iter().map(Vec::len).sum()
    }
}

/// Writes `rows` as a shard at `path` (the caller renames it into place).
pub fn write(rows: &AtariRows, path: &Path) -> anyhow::Result<()> {
    let n = rows.len();
    let blob: Vec<u8> = rows.frames.concat();
    let ends: Vec<u8> = rows
        .frames
        .iter()
        .scan(0u64, |end, f| {
            *end += f.len() as u64;
            Some(*end)
        })
        .flat_map(u64::to_le_bytes)
        .collect();
    let rewards: Vec<u8> = rows.rewards.iter().flat_map(|r| r.to_le_bytes()).collect();
    let view = |dtype, dims: Vec<usize>, data| {
        TensorView::new(dtype, dims, data).context("shard tensor does not match its shape")
    };
    let tensors = vec![
        ("frames", view(Dtype::U8, vec![blob.len()], &blob)?),
        ("frame_ends", view(Dtype::U64, vec![n], &ends)?),
        ("actions", view(Dtype::U8, vec![n], &rows.actions)?),
        ("rewards", view(Dtype::F32, vec![n], &rewards)?),
    ];
    safetensors::serialize_to_file(tensors, None, path)
        .with_context(|| format!("{}: cannot write shard", path.display()))
}

/// The frame blob's length, after checking every tensor of the shard against `rows`.
fn checked(header: &Header, rows: usize, path: &Path) -> anyhow::Result<usize> {
    let blob = header.shape("frames", path)?;
    ensure!(
        blob.len() == 1,
        "{}: tensor 'frames' is not one-dimensional",
        path.display()
    );
    header.check("frames", Dtype::U8, &blob, path)?;
    header.check("frame_ends", Dtype::U64, &[rows], path)?;
    header.check("actions", Dtype::U8, &[rows], path)?;
    header.check("rewards", Dtype::F32, &[rows], path)?;
    Ok(blob[0])
}

/// Checks a shard's header against `rows` without reading its tensors.
pub fn check(path: &Path, rows: usize) -> anyhow::Result<()> {
    let mut file = open_regular(path)?;
    checked(&Header::read(&mut file, path)?, rows, path).map(|_| ())
}

/// Reads rows `start..start + count` of a shard holding `rows` rows.
pub fn read_range(
    path: &Path,
    rows: usize,
    start: usize,
    count: usize,
) -> anyhow::Result<AtariRows> {
    ensure!(
        start.checked_add(count).is_some_and(|end| end <= rows),
        "{}: rows {start}..+{count} asked of {rows}",
        path.display()
    );
    let mut file = open_regular(path)?;
    let header = Header::read(&mut file, path)?;
    let blob_len = checked(&header, rows, path)? as u64;
    let mut read = |name: &str, at: usize, bytes: usize| -> anyhow::Result<Vec<u8>> {
        let mut out = vec![0u8; bytes];
        file.seek(SeekFrom::Start(
            header.data_start + header.locate(name, path)? + at as u64,
        ))
        .and_then(|_| file.read_exact(&mut out))
        .with_context(|| format!("{}: truncated shard", path.display()))?;
        Ok(out)
    };
    // The stream of row `start` begins where row `start - 1`'s ends.
    let from = start.saturating_sub(1);
    let ends: Vec<u64> = read("frame_ends", 8 * from, 8 * (start + count - from))?
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    let (first, ends) = if start == 0 {
        (0, &ends[..])
    } else {
        (ends[0], &ends[1..])
    };
    let mut bounds = Vec::with_capacity(count);
    let mut begin = first;
    for &end in ends {
        ensure!(
            begin <= end && end <= blob_len,
            "{}: frame_ends are not increasing inside the {blob_len}-byte frame data",
            path.display()
        );
        bounds.push((begin - first, end - first));
        begin = end;
    }
    let data = read("frames", first as usize, (begin - first) as usize)?;
    let frames = bounds
        .iter()
        .map(|&(b, e)| data[b as usize..e as usize].to_vec())
        .collect();
    let actions = read("actions", start, count)?;
    let rewards = read("rewards", 4 * start, 4 * count)?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    Ok(AtariRows {
        frames,
        actions,
        rewards,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize) -> AtariRows {
        let mut rows = AtariRows::default();
        for t in 0..n {
            let gray: Vec<u8> = (0..FRAME_BYTES)
                .map(|i| ((i / 84 + t * 7) % 5 * 40) as u8)
                .collect();
            rows.push(&gray, (t % 4) as u8, t as f32 * 0.5).unwrap();
        }
        rows
    }

    #[test]
    fn a_range_reads_back_the_rows_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.safetensors");
        let all = rows(9);
        write(&all, &path).unwrap();
        check(&path, 9).unwrap();
        for (start, count) in [(0, 9), (0, 3), (4, 5), (8, 1)] {
            let got = read_range(&path, 9, start, count).unwrap();
            assert_eq!(got.actions, all.actions[start..start + count]);
            assert_eq!(got.rewards, all.rewards[start..start + count]);
            for t in 0..count {
                assert_eq!(got.frame(t).unwrap(), all.frame(start + t).unwrap());
            }
        }
        assert!(read_range(&path, 9, 5, 5).is_err());
        assert!(
            check(&path, 10)
                .unwrap_err()
                .to_string()
                .contains("frame_ends")
        );
    }

    #[test]
    fn frames_deflate_to_a_fraction_of_their_size() {
        let r = rows(4);
        assert!(
            r.frame_bytes() * 10 < 4 * FRAME_BYTES,
            "{} bytes",
            r.frame_bytes()
        );
    }

    #[test]
    fn a_corrupt_frame_is_an_error_not_a_panic() {
        let mut r = rows(2);
        r.frames[1] = vec![0xff; 40];
        assert!(r.frame(1).is_err());
        let mut short = DeflateEncoder::new(Vec::new(), Compression::new(6));
        short.write_all(&[1, 2, 3]).unwrap();
        r.frames[0] = short.finish().unwrap();
        assert!(r.frame(0).unwrap_err().to_string().contains("3 bytes"));
    }
}
