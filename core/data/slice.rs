//! A smaller dataset cut from a bigger one: chosen episodes copied with their labels, for
//! bundling (assets/demo/) or quick experiments.

use std::path::Path;

use anyhow::{Context, ensure};

use super::dataset::Dataset;
use super::manifest::{MANIFEST, Manifest, ShardRecord, SliceSource};
use super::shard::Rows;
use crate::atomic::PendingDir;

/// Copies episodes `indices` of `dataset` into a new dataset at `out`, in one shard. Labels
/// are kept: label ranks are renumbered in their original order, so the labeled episodes
/// still come first and `with_label_fraction` redraws splits nested as before.
pub fn slice(
    dataset: &Dataset,
    indices: &[usize],
    out: &Path,
    force: bool,
) -> anyhow::Result<Manifest> {
    ensure!(!indices.is_empty(), "a slice needs at least one episode");
    let pending = PendingDir::create(out, force, crate::data::manifest::MANIFEST, "dataset")?;
    let mut manifest = dataset.manifest().clone();
    let mut rows = Rows::default();
    let mut episodes = Vec::with_capacity(indices.len());
    for (new, &i) in indices.iter().enumerate() {
        ensure!(
            i < dataset.len(),
            "episode {i} is not in the dataset ({} episodes)",
            dataset.len()
        );
        let episode = dataset.episode(i)?;
        let mut record = episode.record.clone();
        record.index = new;
        record.shard = 0;
        record.offset = rows.len();
        rows.extend(episode.rows);
        episodes.push(record);
    }
    let mut order: Vec<usize> = (0..episodes.len()).collect();
    order.sort_by_key(|&k| episodes[k].label_rank);
    for (rank, k) in order.into_iter().enumerate() {
        episodes[k].label_rank = rank;
    }
    let labeled = episodes.iter().filter(|e| e.labeled).count();
    manifest.label_fraction = labeled as f64 / episodes.len() as f64;
    let file = "episodes-00000.safetensors".to_string();
    rows.write(&pending.path().join(&file), dataset.shape())?;
    manifest.shards = vec![ShardRecord {
        file,
        rows: rows.len(),
    }];
    manifest.episodes = episodes;
    manifest.source = Some(match &dataset.manifest().source {
        // A slice of a slice points at the first dataset.
        Some(s) => SliceSource {
            dataset: s.dataset.clone(),
            episodes: indices.iter().map(|&i| s.episodes[i]).collect(),
        },
        None => SliceSource {
            dataset: dir_name(dataset.dir()),
            episodes: indices.to_vec(),
        },
    });
    manifest.validate().context("the sliced manifest")?;
    pending.write_file(MANIFEST, &serde_json::to_vec_pretty(&manifest)?)?;
    pending.commit()?;
    Ok(manifest)
}

/// A directory's last component ("data100k" for "/work/data100k/"), or the path itself.
pub fn dir_name(dir: &Path) -> String {
    dir.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string())
}
