//! Target against achieved normalised return, one panel per game: each variant's (a run's)
//! instructions as lines through the mean at each target with standard-error bars, the
//! no-instruction baseline as a flat line, and the diagonal a perfect follower would trace.

use image::RgbImage;
use tiny_skia::{Color, Pixmap};

use crate::plot::{COLOURS, stroke, to_rgb};
use crate::text;
use groot_core::eval::returns::{ReturnColumn, ReturnInstruction};

const PANEL: u32 = 380;
const MARGIN: f32 = 48.0;
const TITLE_H: u32 = 56;
/// The target axis spans this either side of 0.
const X_HALF: f32 = 1.5;

/// One variant: a name (WSL, SSL) and its evaluation's columns.
pub struct Variant {
    pub name: String,
    pub columns: Vec<ReturnColumn>,
}

/// One drawn series: a variant's instruction.
struct Series<'a> {
    label: String,
    colour: [u8; 3],
    column: &'a ReturnColumn,
}

/// The plot of every game found in the first variant, two panels a row.
pub fn returns_plot(variants: &[Variant]) -> RgbImage {
    let games: Vec<_> = variants
        .first()
        .and_then(|v| v.columns.first())
        .map(|c| c.games.iter().map(|g| g.game).collect())
        .unwrap_or_default();
    let series: Vec<Series> = variants
        .iter()
        .flat_map(|v| v.columns.iter().map(move |c| (v, c)))
        .enumerate()
        .map(|(k, (v, c))| Series {
            label: format!("{} {}", v.name, c.instruction.name()),
            colour: COLOURS[k % COLOURS.len()],
            column: c,
        })
        .collect();
    let rows = games.len().div_ceil(2).max(1) as u32;
    let mut pixmap = Pixmap::new(2 * PANEL, TITLE_H + rows * PANEL).expect("non-zero size");
    pixmap.fill(Color::WHITE);
    let mut labels = Vec::new();
    for (g, game) in games.iter().enumerate() {
        let origin = ((g as u32 % 2) * PANEL, TITLE_H + (g as u32 / 2) * PANEL);
        labels.extend(panel(&mut pixmap, origin, *game, &series));
    }
    let mut image = to_rgb(&pixmap);
    text::draw(
        &mut image,
        "achieved normalised return (mean ± s.e.) against the target",
        12.0,
        6.0,
        16.0,
        [40, 40, 40],
    );
    let mut x = 12.0;
    for s in &series {
        text::draw(&mut image, &s.label, x, 30.0, 15.0, s.colour);
        x += 16.0 + 8.0 * s.label.len() as f32;
    }
    for (s, x, y, size) in labels {
        text::draw(&mut image, &s, x, y, size, [60, 60, 60]);
    }
    image
}

type Label = (String, f32, f32, f32);

fn panel(
    pixmap: &mut Pixmap,
    (ox, oy): (u32, u32),
    game: groot_core::env::atari::Game,
    series: &[Series],
) -> Vec<Label> {
    let (x0, x1) = (ox as f32 + MARGIN, (ox + PANEL) as f32 - 12.0);
    let (y0, y1) = (oy as f32 + 30.0, (oy + PANEL) as f32 - MARGIN + 12.0);
    let rows: Vec<_> = series
        .iter()
        .filter_map(|s| {
            s.column
                .games
                .iter()
                .find(|g| g.game == game)
                .map(|g| (s, g))
        })
        .collect();
    let means = rows
        .iter()
        .flat_map(|(_, g)| g.targets.iter().map(|t| t.achieved()))
        .flat_map(|(m, e)| [m - e, m + e]);
    let (lo, hi) = means.fold((-X_HALF as f64, X_HALF as f64), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (lo, hi) = ((lo - 0.1) as f32, (hi + 0.1) as f32);
    let px = |x: f32, y: f32| {
        (
            x0 + (x1 - x0) * (x + X_HALF) / (2.0 * X_HALF),
            y1 - (y1 - y0) * (y - lo) / (hi - lo),
        )
    };
    let grey = [150, 150, 150];
    stroke(
        pixmap,
        &[(x0, y0), (x0, y1), (x1, y1)],
        [120, 120, 120],
        1.0,
        255,
    );
    let diagonal = [
        px(-X_HALF, -X_HALF.max(lo)),
        px(X_HALF.min(hi), X_HALF.min(hi)),
    ];
    stroke(pixmap, &diagonal, grey, 1.0, 120);
    for (s, g) in &rows {
        let points: Vec<(f32, f32, f32)> = g
            .targets
            .iter()
            .map(|t| {
                let (m, e) = t.achieved();
                (t.target.unwrap_or(f64::NAN) as f32, m as f32, e as f32)
            })
            .collect();
        if s.column.instruction == ReturnInstruction::None {
            let m = points.first().map_or(0.0, |p| p.1);
            stroke(pixmap, &[px(-X_HALF, m), px(X_HALF, m)], s.colour, 1.5, 160);
            continue;
        }
        let line: Vec<(f32, f32)> = points.iter().map(|&(x, m, _)| px(x, m)).collect();
        stroke(pixmap, &line, s.colour, 2.5, 255);
        for &(x, m, e) in &points {
            stroke(pixmap, &[px(x, m - e), px(x, m + e)], s.colour, 1.5, 255);
        }
    }
    let mut labels = vec![(game.name().to_string(), x0 + 6.0, oy as f32 + 8.0, 16.0)];
    for (v, tick) in [(-1.0f32, "-1"), (0.0, "0"), (1.0, "+1")] {
        let (x, _) = px(v, lo);
        labels.push((tick.into(), x - 8.0, y1 + 6.0, 13.0));
        if (lo..=hi).contains(&v) {
            let (_, y) = px(-X_HALF, v);
            labels.push((tick.into(), ox as f32 + 12.0, y - 8.0, 13.0));
        }
    }
    labels.push(("target".into(), (x0 + x1) / 2.0 - 20.0, y1 + 22.0, 13.0));
    let correlations = rows
        .iter()
        .filter(|(s, _)| s.column.instruction != ReturnInstruction::None)
        .filter_map(|(s, g)| g.spearman.map(|rho| format!("{}: rho {rho:+.2}", s.label)));
    for (k, line) in correlations.enumerate() {
        labels.push((line, x0 + 8.0, y0 + 4.0 + 15.0 * k as f32, 12.0));
    }
    labels
}
