//! Top-down RGB frames drawn with tiny-skia, anti-aliased.
//!
//! The board fills the whole image: rows run along x (the top row is the board's top edge,
//! x = 0.15) and columns along y (the left column is y = -0.3048). A square image therefore
//! stretches the board's 0.45 m height a little more than its 0.61 m width; the policy sees
//! the same mapping everywhere, and every pixel shows the board.

use super::blocks::Block;
use super::board::{X_MAX, X_MIN, Y_MAX, Y_MIN};
use super::physics::{BlockState, EFFECTOR_RADIUS};
use super::scene::Scene;
use super::tasks::Region;
use crate::env::Frame;
use rapier2d::glamx::Vec2;
use tiny_skia::{Color, FillRule, Paint, Path, PathBuilder, Pixmap, Stroke, Transform};

/// The board's colour, (.2, .2, .2).
const BOARD: [f32; 3] = [0.2, 0.2, 0.2];
/// The effector seen from above.
const EFFECTOR: [f32; 3] = [0.85, 0.85, 0.85];
/// Goal regions in annotated frames: white, mostly transparent.
const REGION_ALPHA: f32 = 0.25;

/// Draws scenes at one image size.
pub struct Renderer {
    pixmap: Pixmap,
    to_pixel: Transform,
    blocks: Vec<(Path, Paint<'static>)>,
    effector: Paint<'static>,
}

impl Renderer {
    /// A renderer for `blocks` at `width` x `height` pixels.
    pub fn new(blocks: &[Block], width: u32, height: u32) -> anyhow::Result<Self> {
        let pixmap = Pixmap::new(width, height)
            .ok_or_else(|| anyhow::anyhow!("cannot render a {width}x{height} image"))?;
        let a = width as f32 / (Y_MAX - Y_MIN);
        let b = height as f32 / (X_MAX - X_MIN);
        // (x, y) -> (column, row) = (a (y - Y_MIN), b (x - X_MIN)).
        let to_pixel = Transform::from_row(0.0, b, a, 0.0, -a * Y_MIN, -b * X_MIN);
        let blocks = blocks
            .iter()
            .map(|b| {
                (
                    polygon_path(&b.shape().outline()),
                    paint(b.colour().rgb(), 1.0),
                )
            })
            .collect();
        Ok(Self {
            pixmap,
            to_pixel,
            blocks,
            effector: paint(EFFECTOR, 1.0),
        })
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.pixmap.width()
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.pixmap.height()
    }

    /// The observation a policy sees: board, blocks, effector.
    pub fn render(&mut self, scene: &Scene) -> Frame {
        self.draw_scene(scene, None);
        self.frame()
    }

    /// The same frame with the goal region drawn on the board, for people only.
    pub fn render_annotated(&mut self, scene: &Scene, region: &Region) -> Frame {
        self.draw_scene(scene, Some(region));
        self.frame()
    }

    fn draw_scene(&mut self, scene: &Scene, region: Option<&Region>) {
        let [r, g, b] = BOARD;
        self.pixmap
            .fill(Color::from_rgba(r, g, b, 1.0).expect("valid colour"));
        if let Some(region) = region {
            self.draw_region(region);
        }
        for ((path, paint), state) in self.blocks.iter().zip(&scene.state.blocks) {
            let transform = self.to_pixel.pre_concat(block_transform(state));
            self.pixmap
                .fill_path(path, paint, FillRule::Winding, transform, None);
        }
        let e = scene.effector();
        if let Some(tip) = PathBuilder::from_circle(e.x, e.y, EFFECTOR_RADIUS) {
            self.pixmap
                .fill_path(&tip, &self.effector, FillRule::Winding, self.to_pixel, None);
        }
    }

    fn draw_region(&mut self, region: &Region) {
        let path = match *region {
            Region::Disc { centre, radius } => PathBuilder::from_circle(centre.x, centre.y, radius),
            Region::Capsule { from, to, radius } => capsule_path(from, to, radius),
        };
        let Some(path) = path else { return };
        let fill = paint([1.0, 1.0, 1.0], REGION_ALPHA);
        self.pixmap
            .fill_path(&path, &fill, FillRule::Winding, self.to_pixel, None);
        let outline = paint([1.0, 1.0, 1.0], 0.8);
        // A hairline stroke: width 0 draws one pixel wide whatever the transform.
        let stroke = Stroke {
            width: 0.0,
            ..Stroke::default()
        };
        self.pixmap
            .stroke_path(&path, &outline, &stroke, self.to_pixel, None);
    }

    fn frame(&self) -> Frame {
        let rgb = self
            .pixmap
            .data()
            .chunks_exact(4)
            .flat_map(|px| [px[0], px[1], px[2]])
            .collect();
        Frame::new(self.width(), self.height(), rgb).expect("the pixmap has width x height pixels")
    }
}

/// The block's frame to the board's.
fn block_transform(state: &BlockState) -> Transform {
    let (c, s) = (state.rotation.re, state.rotation.im);
    Transform::from_row(c, s, -s, c, state.position.x, state.position.y)
}

fn paint(rgb: [f32; 3], alpha: f32) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color(Color::from_rgba(rgb[0], rgb[1], rgb[2], alpha).expect("valid colour"));
    paint.anti_alias = true;
    paint
}

fn polygon_path(points: &[Vec2]) -> Path {
    let mut pb = PathBuilder::new();
    pb.move_to(points[0].x, points[0].y);
    for p in &points[1..] {
        pb.line_to(p.x, p.y);
    }
    pb.close();
    pb.finish()
        .expect("block outlines have at least three points")
}

/// A stadium: the points within `radius` of the segment.
fn capsule_path(from: Vec2, to: Vec2, radius: f32) -> Option<Path> {
    let along = (to - from).normalize_or_zero();
    let angle = along.to_angle();
    let arc = |centre: Vec2, start: f32| {
        (0..=16).map(move |k| {
            let t = start + std::f32::consts::PI * k as f32 / 16.0;
            centre + Vec2::from_angle(t) * radius
        })
    };
    let half_turn = std::f32::consts::FRAC_PI_2;
    let points: Vec<Vec2> = arc(to, angle - half_turn)
        .chain(arc(from, angle + half_turn))
        .collect();
    Some(polygon_path(&points))
}
