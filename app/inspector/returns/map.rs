//! The return panel's map: reference episodes by t-SNE of their video latents, coloured by normalised return, with e(z | r) for a ladder of returns placed among them.

use super::*;
use crate::inspector::job::Worker;
use crate::inspector::latent_map::{map, place_among};
use crate::inspector::paint::ramp;
use egui::Color32;
use egui_plot::{Line, MarkerShape, Plot, PlotPoints, Points};
use groot_core::data::atari::AtariDataset;
use groot_core::env::atari::Game;
use groot_core::eval::returns::References;
use groot_core::model::Agent;
use std::path::Path;

impl ReturnsPanel {
    pub(super) fn map_view(&mut self, ui: &mut egui::Ui, s: &Source, side: f32) {
        ui.label(egui::RichText::new("Reference episodes in z").strong());
        let Some(m) = self.map.clone() else {
            if s.data.is_none() {
                ui.label(
                    "Open the run's Atari dataset (File ▸ Open…, or drop it) to map its episodes.",
                );
            }
            return;
        };
        ui.weak(format!(
            "{} {}: e(z | o_1:N) by t-SNE (perplexity {:.0}, {:.1} s), coloured by normalised return; ◆ e(z | r) for r = -2 … 2; + the slider's target",
            m.points.len(),
            m.which,
            m.tsne.0,
            m.tsne.1
        ));
        ramp_key(ui);
        let shapes: Vec<String> = s
            .games
            .iter()
            .enumerate()
            .map(|(g, r)| format!("{} {}", r.game.name(), SHAPE_NAMES[g % SHAPE_NAMES.len()]))
            .collect();
        ui.weak(format!("markers: {}", shapes.join(", ")));
        let target = (!self.no_instruction).then(|| self.target_on(&m, s));
        let games: Vec<Game> = s.games.iter().map(|g| g.game).collect();
        Plot::new("return map")
            .width(side)
            .height(side)
            .data_aspect(1.0)
            .show_axes(false)
            .show(ui, |plot| {
                for (p, xy) in m.points.iter().zip(&m.xy) {
                    let g = games.iter().position(|&g| g == p.game).unwrap_or(0);
                    plot.add(
                        Points::new(p.game.name(), vec![[xy[0].into(), xy[1].into()]])
                            .shape(game_shape(g))
                            .color(level_colour(p.level))
                            .radius(3.5),
                    );
                }
                let ladder: Vec<[f64; 2]> = m
                    .ladder
                    .iter()
                    .map(|(_, xy)| [xy[0].into(), xy[1].into()])
                    .collect();
                plot.add(
                    Line::new("e(z | r)", PlotPoints::from(ladder.clone()))
                        .color(Color32::from_gray(160)),
                );
                for ((r, _), at) in m.ladder.iter().zip(ladder) {
                    plot.add(
                        Points::new("e(z | r)", vec![at])
                            .shape(MarkerShape::Diamond)
                            .color(level_colour(f64::from(*r)))
                            .radius(6.0),
                    );
                }
                if let Some(xy) = target {
                    plot.add(
                        Points::new("target", vec![[xy[0].into(), xy[1].into()]])
                            .shape(MarkerShape::Plus)
                            .color(Color32::from_rgb(230, 0, 120))
                            .radius(10.0),
                    );
                }
            });
    }
    /// Where e(z | target) lands on the map, computed once per target.
    pub(super) fn target_on(&mut self, m: &ReturnMap, s: &Source) -> [f32; 2] {
        match self.target_at {
            Some((r, xy)) if r == self.target => xy,
            _ => {
                let xy = m.place(&s.checkpoint.agent.encode_return(self.target).mu);
                self.target_at = Some((self.target, xy));
                xy
            }
        }
    }
}

/// Embeds the reference episodes (the run's held-out ones when `data` is its dataset, else
/// every episode) and maps them, with e(z | r) over the ladder placed among them.
pub(super) fn build_map(
    agent: &Agent,
    held: Option<&groot_core::run::HeldOut>,
    data: &AtariDataset,
    w: &Worker,
) -> anyhow::Result<ReturnMap> {
    let own = held.filter(|h| same_dir(Path::new(&h.dataset), data.dir()));
    let (episodes, which) = match own {
        Some(h) => (h.validation.clone(), "held-out episodes"),
        None => (
            (0..data.len()).collect(),
            "episodes (of a dataset the run does not name)",
        ),
    };
    w.stage("embedding episodes", episodes.len());
    let refs = References::embed(agent, data, &episodes, || {
        w.abort_if_cancelled();
        w.tick();
    })?;
    anyhow::ensure!(
        refs.latents.len() >= 4,
        "{}: fewer than 4 episodes to map",
        data.dir().display()
    );
    let (xy, perplexity, seconds) = map(&refs.latents, 30.0, w)?;
    let mus: Vec<&[f32]> = refs.latents.iter().map(Vec::as_slice).collect();
    let ladder = LADDER
        .iter()
        .map(|&r| (r, place_among(&mus, &xy, &agent.encode_return(r).mu)))
        .collect();
    let ids = refs.episodes.iter().zip(&refs.games).zip(&refs.levels);
    let points: Vec<ReturnPoint> = ids
        .zip(refs.latents)
        .map(|(((&episode, &game), &level), mu)| ReturnPoint {
            episode,
            game,
            level,
            mu,
        })
        .collect();
    Ok(ReturnMap {
        points,
        xy,
        ladder,
        which,
        tsne: (perplexity, seconds),
    })
}

pub(super) fn level_colour(level: f64) -> Color32 {
    ramp(((level - LEVELS.0) / (LEVELS.1 - LEVELS.0)) as f32)
}

/// The colour ramp's key, -2 to 2.
pub(super) fn ramp_key(ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        ui.weak(format!("{:+}", LEVELS.0));
        for k in 0..=16 {
            let level = LEVELS.0 + (LEVELS.1 - LEVELS.0) * k as f64 / 16.0;
            ui.colored_label(level_colour(level), "■");
        }
        ui.weak(format!("{:+} normalised return", LEVELS.1));
    });
}
