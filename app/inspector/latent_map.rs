//! The latent map behind the explorer, computed on worker threads: dataset latents, their
//! t-SNE, and where a new latent lands on it.

use std::collections::HashMap;

use groot_core::data::Dataset;
use groot_core::env::Frame;
use groot_core::env::tabletop::blocks::Block;
use groot_core::env::tabletop::tasks::{Family, Objective};
use groot_core::latent::embed::{Alignment, Retrieval, alignment, retrieval};
use groot_core::latent::{TsneOptions, embed_dataset, tsne};
use groot_core::model::Agent;
use groot_core::run::HeldOut;
use groot_core::train::batch::Corpus;

use super::job::Worker;

/// Neighbours that place a new latent on the map.
pub const NEIGHBOURS: usize = 5;

/// One marker of the map.
#[derive(Clone, Debug)]
pub struct MapPoint {
    /// Dataset episode.
    pub episode: usize,
    /// Task family.
    pub family: Family,
    /// The block the task moves.
    pub block: Block,
    /// Whether its label was visible in training.
    pub labeled: bool,
    /// A video (true) or its instruction (false).
    pub video: bool,
    /// The instruction.
    pub instruction: String,
    /// The latent's mean.
    pub mu: Vec<f32>,
    /// Whether the checkpoint trained on its episode (None: not known for this dataset).
    pub trained: Option<bool>,
}

/// Everything the map shows.
pub struct Embedding {
    /// Videos first, then their texts in the same order.
    pub points: Vec<MapPoint>,
    /// t-SNE coordinates of `points`.
    pub xy: Vec<[f32; 2]>,
    /// Per video: frames of its first segment (for previews and as an instruction).
    pub clips: HashMap<usize, Vec<Frame>>,
    /// The perplexity used.
    pub perplexity: f32,
    /// Seconds spent in t-SNE.
    pub tsne_seconds: f32,
    /// Retrieval from each video to the sentences, in z.
    pub retrieval: Retrieval,
    /// The confusion of video families by nearest sentence, and own-against-other distances.
    pub alignment: Alignment,
}

/// Embeds the first `n` episodes and maps them; `held_out` (the checkpoint's split) marks
/// which episodes it trained on.
pub fn embed(
    agent: &Agent,
    held_out: Option<&HeldOut>,
    data: &Dataset,
    n: usize,
    segment: usize,
    perplexity: f32,
    w: &Worker,
) -> anyhow::Result<Embedding> {
    w.stage("reading episodes", 0);
    let indices: Vec<usize> = (0..n).collect();
    let corpus = Corpus::load_episodes(data, agent.tokenizer(), agent.config(), &indices)?;
    w.check()?;
    w.stage("embedding", n);
    let positions: Vec<usize> = (0..n).collect();
    let latents = embed_dataset(agent, &corpus, &positions, segment, || {
        w.abort_if_cancelled();
        w.tick();
    })?;
    let (retrieval, alignment) = (retrieval(&latents), alignment(&latents));
    let points: Vec<MapPoint> = latents
        .into_iter()
        .map(|l| {
            let e = corpus.episode(l.episode);
            MapPoint {
                episode: indices[l.episode],
                family: l.family,
                block: e.record.task.moved_block(),
                labeled: l.labeled,
                video: l.modality == "video",
                instruction: l.instruction,
                mu: l.mu,
                trained: held_out.and_then(|h| h.trained_on(data, indices[l.episode])),
            }
        })
        .collect();
    let clips = positions
        .iter()
        .map(|&k| {
            let e = corpus.episode(k);
            let frames = (0..=e.length().min(segment)).map(|t| e.frame(t)).collect();
            (indices[k], frames)
        })
        .collect();
    let mus: Vec<Vec<f32>> = points.iter().map(|p| p.mu.clone()).collect();
    let (xy, perplexity, tsne_seconds) = map(&mus, perplexity, w)?;
    Ok(Embedding {
        points,
        xy,
        clips,
        perplexity,
        tsne_seconds,
        retrieval,
        alignment,
    })
}

/// t-SNE of `mus`: coordinates, the perplexity used (lowered to what the count allows) and
/// seconds taken. The same points give the same map on any number of threads.
pub fn map(
    mus: &[Vec<f32>],
    perplexity: f32,
    w: &Worker,
) -> anyhow::Result<(Vec<[f32; 2]>, f32, f32)> {
    let options = TsneOptions {
        perplexity: perplexity.min((mus.len().saturating_sub(1)) as f32 / 3.0 - 0.01),
        ..TsneOptions::default()
    };
    w.stage("t-SNE epochs", options.epochs);
    let start = std::time::Instant::now();
    let xy = tsne(mus, options, |epoch| {
        w.abort_if_cancelled();
        w.set_done(epoch + 1);
    })?;
    Ok((xy, options.perplexity, start.elapsed().as_secs_f32()))
}

/// Where a new latent lands: the inverse-distance-weighted mean position of its
/// `NEIGHBOURS` nearest map latents in z.
pub fn place(e: &Embedding, mu: &[f32]) -> [f32; 2] {
    let mus: Vec<&[f32]> = e.points.iter().map(|p| p.mu.as_slice()).collect();
    place_among(&mus, &e.xy, mu)
}

/// [`place`] among latents `mus` drawn at `xy`.
pub fn place_among(mus: &[&[f32]], xy: &[[f32; 2]], mu: &[f32]) -> [f32; 2] {
    let mut by_distance: Vec<(f32, usize)> = mus
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let d = m.iter().zip(mu).map(|(a, b)| (a - b).powi(2)).sum::<f32>();
            (d.sqrt(), i)
        })
        .collect();
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
    let near = &by_distance[..NEIGHBOURS.min(by_distance.len())];
    let weights: Vec<f32> = near.iter().map(|(d, _)| 1.0 / (d + 1e-6)).collect();
    let total: f32 = weights.iter().sum();
    let mut at = [0.0; 2];
    for ((_, i), w) in near.iter().zip(&weights) {
        at[0] += xy[*i][0] * w / total;
        at[1] += xy[*i][1] * w / total;
    }
    at
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(mu: Vec<f32>) -> MapPoint {
        MapPoint {
            episode: 0,
            family: Family::Separate,
            block: Block::ALL[0],
            labeled: true,
            video: true,
            instruction: String::new(),
            mu,
            trained: None,
        }
    }

    fn embedding() -> Embedding {
        let mus = [
            [0.0, 0.0],
            [10.0, 0.0],
            [0.0, 10.0],
            [10.0, 10.0],
            [5.0, 5.0],
            [20.0, 20.0],
        ];
        Embedding {
            points: mus.iter().map(|m| point(m.to_vec())).collect(),
            xy: mus.iter().map(|m| [m[0] * 2.0, m[1] * 3.0]).collect(),
            clips: HashMap::new(),
            perplexity: 1.0,
            tsne_seconds: 0.0,
            retrieval: Retrieval::default(),
            alignment: Alignment::default(),
        }
    }

    #[test]
    fn a_latent_equal_to_a_map_point_lands_on_it() {
        let e = embedding();
        let at = place(&e, &[10.0, 0.0]);
        assert!((at[0] - 20.0).abs() < 1e-3 && at[1].abs() < 1e-3, "{at:?}");
    }

    #[test]
    fn a_latent_lands_at_the_inverse_distance_mean_of_its_five_nearest() {
        let e = embedding();
        let q = [7.0f32, 5.0];
        let weighted = |ids: &[usize]| {
            let w: Vec<f32> = ids
                .iter()
                .map(|&i| {
                    1.0 / e.points[i]
                        .mu
                        .iter()
                        .zip(&q)
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f32>()
                        .sqrt()
                })
                .collect();
            let total: f32 = w.iter().sum();
            let axis = |k: usize| {
                ids.iter()
                    .zip(&w)
                    .map(|(&i, w)| e.xy[i][k] * w / total)
                    .sum::<f32>()
            };
            [axis(0), axis(1)]
        };
        let at = place(&e, &q);
        let five = weighted(&[0, 1, 2, 3, 4]);
        let six = weighted(&[0, 1, 2, 3, 4, 5]);
        assert!(
            (at[0] - five[0]).abs() < 1e-4 && (at[1] - five[1]).abs() < 1e-4,
            "{at:?} vs {five:?}"
        );
        assert!(
            (six[0] - five[0]).abs() > 0.5,
            "the far point would have moved it"
        );
    }
}

/// Writes the map's points as CSV: one row per marker with its episode, whether it is a
/// video or a text, its family, moved block, label visibility, t-SNE position and
/// instruction.
pub fn write_csv(e: &Embedding, path: &std::path::Path) -> anyhow::Result<()> {
    let mut out = String::from("episode,kind,family,block,labeled,x,y,instruction\n");
    for (p, xy) in e.points.iter().zip(&e.xy) {
        out += &format!(
            "{},{},{},{},{},{},{},\"{}\"\n",
            p.episode,
            if p.video { "video" } else { "text" },
            p.family,
            p.block.full_name(),
            p.labeled,
            xy[0],
            xy[1],
            p.instruction.replace('"', "\"\"")
        );
    }
    groot_core::atomic::write_atomic(path, out.as_bytes())
}

/// Side of the PNG [`write_png`] draws, pixels.
pub const PNG_SIDE: u32 = 800;

/// Draws the map as the explorer shows it (filled discs for videos, hollow diamonds for
/// texts, point k in `colours[k]`, on the map's dark ground) to a PNG of [`PNG_SIDE`]
/// pixels a side.
pub fn write_png(e: &Embedding, colours: &[[u8; 3]], path: &std::path::Path) -> anyhow::Result<()> {
    anyhow::ensure!(
        colours.len() == e.points.len(),
        "{}: {} colours for {} points",
        path.display(),
        colours.len(),
        e.points.len()
    );
    let mut image = image::RgbImage::from_pixel(PNG_SIDE, PNG_SIDE, image::Rgb([12, 12, 12]));
    for ((p, xy), rgb) in e.points.iter().zip(&e.xy).zip(colours) {
        let [x, y] = png_position(e, *xy);
        let rgb = image::Rgb(*rgb);
        for dy in -6i32..=6 {
            for dx in -6i32..=6 {
                let (d, r) = ((dx.abs() + dy.abs()) as f32, (dx * dx + dy * dy) as f32);
                let on = if p.video {
                    r <= 16.0
                } else {
                    (4.0..=5.5).contains(&d)
                };
                let (px, py) = (x as i32 + dx, y as i32 + dy);
                if on && (0..PNG_SIDE as i32).contains(&px) && (0..PNG_SIDE as i32).contains(&py) {
                    image.put_pixel(px as u32, py as u32, rgb);
                }
            }
        }
    }
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgb8(image).write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    groot_core::atomic::write_atomic(path, &bytes)
}

/// Where a map position lands in [`write_png`]'s picture: the points' bounding square with
/// a 5% margin, y up.
pub fn png_position(e: &Embedding, xy: [f32; 2]) -> [u32; 2] {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for p in &e.xy {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6);
    let side = PNG_SIDE as f32;
    let scale = side * 0.9 / span;
    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let x = side / 2.0 + (xy[0] - centre[0]) * scale;
    let y = side / 2.0 - (xy[1] - centre[1]) * scale;
    [
        x.clamp(0.0, side - 1.0) as u32,
        y.clamp(0.0, side - 1.0) as u32,
    ]
}
