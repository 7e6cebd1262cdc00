//! The exact left-right mirror of an episode, for data augmentation.
//!
//! The board is symmetric about y = 0 ("left" is small y), so reflecting y -> -y maps every
//! layout, action and task onto another valid one: frames flip their columns, actions and
//! velocities negate their y component, angular velocity changes sign, and sentences swap
//! "left" and "right". A block must also map onto itself: every outline in
//! [`super::blocks`] (moon, star and pentagon pointing along local +y, the square) is
//! symmetric about its local y axis, so a block at yaw θ mirrors to the same block at
//! yaw π - θ, the rotation (re, im) becoming (-re, im). For the square, -θ would do as
//! well; one rule for all four keeps [`mirror_state`] free of the block list. Any point
//! fixed to a block on its local y axis (the bounding-box centre, the centre of mass, the
//! pentagon's mesh origin) therefore mirrors to the same point of the mirrored block.
//!
//! Every step is a sign change, so mirroring twice gives back the input bit for bit, and
//! the success tests, which only compare distances, give the same verdicts. Frames agree
//! with flipped frames up to anti-aliasing at edges: tiny-skia resolves a quarter pixel
//! horizontally, and a span end can round one way in a frame and the other in its mirror.
//!
//! The physics is not exactly mirror-equivariant. Moon and star are compounds of convex
//! pieces; where the effector or a block presses on the seam between two pieces, rapier's
//! Gauss-Seidel solver, which visits contacts one after the other, splits the push between
//! the two pieces differently in the mirror (in one traced moon push, 40/60 in the original
//! and 0/100 in its mirror). One mirrored step then lands up to about half a millimetre
//! from the mirrored record, and a whole episode replayed open loop can drift by
//! centimetres: pushes amplify small differences (nudging one block by a micrometre makes
//! the original drift by millimetres too). The mirrored record itself is exact; use it,
//! not a re-simulation.
//!
//! No top-bottom flip: x -> 0.75 - x maps the board onto itself but not the nine absolute
//! locations (they sit 0.025 m towards the robot, so the top row at x = 0.125 would land at
//! 0.625 instead of 0.575), "towards your base" has no mirror image, and 0.75 - x rounds, so
//! flipping twice would not be the identity.

use super::TabletopState;
use super::physics::{BlockState, SimState};
use super::tasks::{
    BlockToAbsoluteLocation, BlockToBlockRelativeLocation, BlockToRelativeLocation, Direction,
    Location, Task,
};
use crate::env::Frame;
use rapier2d::glamx::{Rot2, Vec2};

/// Words that name a side, each with its mirror image. The task generators say only
/// "left" and "right"; the other forms cover instructions typed by people.
const SIDE_WORDS: [(&str, &str); 4] = [
    ("left", "right"),
    ("leftmost", "rightmost"),
    ("leftward", "rightward"),
    ("leftwards", "rightwards"),
];

fn mirror_vec(v: Vec2) -> Vec2 {
    Vec2::new(v.x, -v.y)
}

/// The block's rotation for the mirrored scene: yaw θ -> π - θ (see the module docs).
fn mirror_rotation(r: Rot2) -> Rot2 {
    Rot2 {
        re: -r.re,
        im: r.im,
    }
}

/// The mirror image of one block's pose and velocity.
pub fn mirror_block(b: &BlockState) -> BlockState {
    BlockState {
        position: mirror_vec(b.position),
        rotation: mirror_rotation(b.rotation),
        linvel: mirror_vec(b.linvel),
        angvel: -b.angvel,
    }
}

/// The mirror image of the table: every block and the effector reflected across y = 0.
pub fn mirror_state(state: &SimState) -> SimState {
    SimState {
        blocks: state.blocks.iter().map(mirror_block).collect(),
        effector: mirror_vec(state.effector),
    }
}

/// The mirror image of an action `(dx, dy)`.
pub fn mirror_action(action: [f32; 2]) -> [f32; 2] {
    [action[0], -action[1]]
}

/// The frame with its columns in reverse order (columns run along y).
pub fn mirror_frame(frame: &Frame) -> Frame {
    let row = frame.width as usize * 3;
    let mut rgb = Vec::with_capacity(frame.rgb.len());
    for line in frame.rgb.chunks_exact(row) {
        for px in line.chunks_exact(3).rev() {
            rgb.extend_from_slice(px);
        }
    }
    Frame {
        width: frame.width,
        height: frame.height,
        rgb,
    }
}

/// The location on the other side of the board (the middle column maps onto itself).
pub fn mirror_location(location: Location) -> Location {
    match location {
        Location::TopLeft => Location::TopRight,
        Location::TopRight => Location::TopLeft,
        Location::CenterLeft => Location::CenterRight,
        Location::CenterRight => Location::CenterLeft,
        Location::BottomLeft => Location::BottomRight,
        Location::BottomRight => Location::BottomLeft,
        Location::Top | Location::Center | Location::Bottom => location,
    }
}

/// The direction with left and right swapped.
pub fn mirror_direction(direction: Direction) -> Direction {
    match direction {
        Direction::Left => Direction::Right,
        Direction::Right => Direction::Left,
        Direction::UpLeft => Direction::UpRight,
        Direction::UpRight => Direction::UpLeft,
        Direction::DownLeft => Direction::DownRight,
        Direction::DownRight => Direction::DownLeft,
        Direction::Up | Direction::Down => direction,
    }
}

/// The task that the mirrored episode carries out. Block-to-block and separate name no
/// side and stay as they are (separate's nearest-first order survives, as the mirror keeps
/// every distance bit for bit).
pub fn mirror_task(task: &Task) -> Task {
    match task {
        Task::BlockToBlock(_) | Task::Separate(_) => task.clone(),
        Task::BlockToAbsoluteLocation(t) => {
            Task::BlockToAbsoluteLocation(BlockToAbsoluteLocation {
                location: mirror_location(t.location),
                ..t.clone()
            })
        }
        Task::BlockToRelativeLocation(t) => {
            Task::BlockToRelativeLocation(BlockToRelativeLocation {
                direction: mirror_direction(t.direction),
                ..t.clone()
            })
        }
        Task::BlockToBlockRelativeLocation(t) => {
            Task::BlockToBlockRelativeLocation(BlockToBlockRelativeLocation {
                direction: mirror_direction(t.direction),
                ..t.clone()
            })
        }
    }
}

/// The sentence with every whole word for a side swapped ("left" <-> "right", and
/// "leftmost", "leftward(s)" likewise), keeping each word's case ("Left", "LEFT").
pub fn mirror_instruction(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 8);
    let mut rest = text;
    while !rest.is_empty() {
        let word_len = rest
            .find(|c: char| !c.is_alphanumeric())
            .unwrap_or(rest.len());
        if word_len == 0 {
            let c = rest.chars().next().expect("rest is not empty");
            out.push(c);
            rest = &rest[c.len_utf8()..];
            continue;
        }
        let (word, tail) = rest.split_at(word_len);
        out.push_str(&mirror_word(word));
        rest = tail;
    }
    out
}

fn mirror_word(word: &str) -> String {
    let lower = word.to_lowercase();
    let Some(image) = SIDE_WORDS.iter().find_map(|&(a, b)| {
        if lower == a {
            Some(b)
        } else if lower == b {
            Some(a)
        } else {
            None
        }
    }) else {
        return word.to_string();
    };
    if word.chars().all(|c| c.is_uppercase()) {
        image.to_uppercase()
    } else if word.chars().next().is_some_and(char::is_uppercase) {
        let mut chars = image.chars();
        chars
            .next()
            .map(|first| first.to_uppercase().chain(chars).collect())
            .unwrap_or_default()
    } else {
        image.to_string()
    }
}

/// The whole episode snapshot mirrored: table now and at reset, task and instruction.
pub fn mirror_episode(episode: &TabletopState) -> TabletopState {
    TabletopState {
        sim: mirror_state(&episode.sim),
        start: mirror_state(&episode.start),
        task: mirror_task(&episode.task),
        instruction: mirror_instruction(&episode.instruction),
        steps: episode.steps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Environment;
    use crate::env::tabletop::blocks::{Block, Shape};
    use crate::env::tabletop::oracle::{Oracle, OracleConfig};
    use crate::env::tabletop::render::Renderer;
    use crate::env::tabletop::scene::Scene;
    use crate::env::tabletop::tasks::{Family, Objective};
    use crate::env::tabletop::{Tabletop, TabletopConfig, TaskSpec};
    use crate::seed::mix;
    use rand::SeedableRng;
    use std::collections::HashSet;

    /// Oracle episodes per family in the replay test.
    const EPISODES_PER_FAMILY: u64 = 3;

    /// A recorded oracle episode: the snapshot at reset, then one state per step.
    struct Recorded {
        start: TabletopState,
        actions: Vec<[f32; 2]>,
        states: Vec<SimState>,
        success: bool,
    }

    fn record(env: &mut Tabletop, family: Family, seed: u64) -> Recorded {
        env.reset(seed, TaskSpec::Family(family)).unwrap();
        let start = env.save();
        let mut oracle = Oracle::new(OracleConfig::default(), mix(seed));
        let (mut actions, mut states) = (Vec::new(), vec![start.sim.clone()]);
        let success = loop {
            let action = oracle.act(env);
            let outcome = env.advance(action);
            actions.push(action);
            states.push(env.scene().state.clone());
            if outcome.done {
                break outcome.success;
            }
        };
        Recorded {
            start,
            actions,
            states,
            success,
        }
    }

    fn all_tasks() -> Vec<Task> {
        use crate::env::tabletop::tasks::{BlockToBlock, Magnitude, Separate};
        let mut tasks = vec![
            Task::BlockToBlock(BlockToBlock {
                block: Block::RedMoon,
                target: Block::BlueCube,
            }),
            Task::Separate(Separate {
                block: Block::GreenStar,
                from: vec![Block::YellowPentagon, Block::BlueMoon],
            }),
        ];
        for location in Location::ALL {
            tasks.push(Task::BlockToAbsoluteLocation(BlockToAbsoluteLocation {
                block: Block::YellowStar,
                location,
            }));
        }
        for direction in Direction::ALL {
            for magnitude in [Magnitude::Near, Magnitude::Far] {
                tasks.push(Task::BlockToRelativeLocation(BlockToRelativeLocation {
                    block: Block::BlueCube,
                    direction,
                    magnitude,
                }));
            }
            tasks.push(Task::BlockToBlockRelativeLocation(
                BlockToBlockRelativeLocation {
                    block: Block::GreenCube,
                    target: Block::RedPentagon,
                    direction,
                },
            ));
        }
        tasks
    }

    /// Every sentence the generator says for `task` in `draws` seeded draws.
    fn sentences(task: &Task, on_table: &[Block], draws: usize, seed: u64) -> HashSet<String> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..draws)
            .map(|_| task.instruction(on_table, &mut rng))
            .collect()
    }

    fn seeded_states() -> Vec<SimState> {
        let mut env = Tabletop::new(TabletopConfig::default()).unwrap();
        let mut states = Vec::new();
        for (k, family) in Family::ALL.into_iter().enumerate() {
            let episode = record(&mut env, family, 100 + k as u64);
            states.extend(episode.states.into_iter().step_by(7));
        }
        states
    }

    #[test]
    fn every_outline_and_origin_is_symmetric_about_its_local_y_axis() {
        for shape in [Shape::Moon, Shape::Cube, Shape::Star, Shape::Pentagon] {
            // The success tests measure from the origin: off the axis, it would not mirror.
            assert_eq!(shape.origin().x, 0.0, "{shape:?}");
            let outline = shape.outline();
            for p in &outline {
                let image = Vec2::new(-p.x, p.y);
                let nearest = outline
                    .iter()
                    .map(|q| q.distance(image))
                    .fold(f32::INFINITY, f32::min);
                assert!(
                    nearest < 1e-7,
                    "{shape:?}: {p} has no mirror vertex ({nearest} m)"
                );
            }
        }
    }

    #[test]
    fn mirroring_a_state_twice_is_the_identity_bit_for_bit() {
        let states = seeded_states();
        assert!(
            states
                .iter()
                .any(|s| s.blocks.iter().any(|b| b.angvel != 0.0))
        );
        for state in &states {
            let twice = mirror_state(&mirror_state(state));
            assert_eq!(twice.to_flat(), state.to_flat());
        }
    }

    #[test]
    fn mirroring_actions_frames_tasks_and_sentences_twice_is_the_identity() {
        for action in [[0.03, -0.02], [-0.1, 0.1], [0.0, 0.0], [0.01, 0.0]] {
            assert_eq!(mirror_action(mirror_action(action)), action);
        }
        for task in all_tasks() {
            assert_eq!(mirror_task(&mirror_task(&task)), task);
            for text in sentences(&task, &Block::ALL, 50, 3) {
                assert_eq!(mirror_instruction(&mirror_instruction(&text)), text);
            }
        }
        let mut env = Tabletop::new(TabletopConfig::default()).unwrap();
        let frame = env.reset(5, TaskSpec::Family(Family::Separate)).unwrap();
        assert_eq!(mirror_frame(&mirror_frame(&frame)), frame);
        assert_ne!(mirror_frame(&frame), frame);
    }

    #[test]
    fn sentences_swap_whole_side_words_and_keep_their_case() {
        assert_eq!(
            mirror_instruction("push the star to the top left corner"),
            "push the star to the top right corner"
        );
        assert_eq!(
            mirror_instruction("Right of the LEFT block, leftmost; not leftover or bright"),
            "Left of the RIGHT block, rightmost; not leftover or bright"
        );
        assert_eq!(
            mirror_instruction("diagonally up and to the left of the red moon"),
            "diagonally up and to the right of the red moon"
        );
        assert_eq!(mirror_instruction("slide it upwards"), "slide it upwards");
    }

    #[test]
    fn side_words_in_generated_sentences_are_only_left_and_right() {
        // Any other word holding "left" or "right" would need its own entry in SIDE_WORDS.
        for task in all_tasks() {
            for text in sentences(&task, &Block::ALL, 300, 11) {
                for word in text.split(|c: char| !c.is_alphanumeric()) {
                    if word.contains("left") || word.contains("right") {
                        assert!(word == "left" || word == "right", "'{word}' in '{text}'");
                    }
                }
            }
        }
    }

    #[test]
    fn mirrored_sentences_are_sentences_the_generator_says_for_the_mirrored_task() {
        for table in [
            crate::env::tabletop::blocks::BlockSet::Eight.blocks(),
            crate::env::tabletop::blocks::BlockSet::Four.blocks(),
        ] {
            for task in all_tasks() {
                if task.blocks().iter().any(|b| !table.contains(b)) {
                    continue;
                }
                let mirrored = sentences(&mirror_task(&task), table, 20_000, 17);
                for text in sentences(&task, table, 300, 19) {
                    let image = mirror_instruction(&text);
                    assert!(
                        mirrored.contains(&image),
                        "'{image}' (from '{text}') is never said for {:?}",
                        mirror_task(&task)
                    );
                }
            }
        }
    }

    /// The largest coverage error one frame may show at an edge: tiny-skia anti-aliases
    /// with a quarter pixel of horizontal resolution, and a span end that rounds one way in
    /// a frame and the other way in its mirror moves a quarter of the pixel's coverage
    /// (0.25 x 255, rounded up) when all four sub-scanlines tie, as along a straight edge.
    const MAX_EDGE_ROUNDING: u8 = 64;

    /// Compares each state's frame, flipped, with its mirror's frame: the largest channel
    /// difference, how many channel values differ, and how many differ away from an edge
    /// (where the flipped frame's 3x3 neighbourhood is one colour).
    fn render_difference(
        width: u32,
        height: u32,
        states: &[SimState],
        mirror: impl Fn(&SimState) -> SimState,
    ) -> (u8, usize, usize) {
        let blocks = TabletopConfig::default().block_set.blocks();
        let mut renderer = Renderer::new(blocks, width, height).unwrap();
        let (w, h) = (width as usize, height as usize);
        let (mut max, mut differing, mut inside) = (0u8, 0usize, 0usize);
        for state in states {
            let flipped = mirror_frame(&renderer.render(&Scene::new(blocks, state)));
            let mirrored = renderer.render(&Scene::new(blocks, &mirror(state)));
            let px = |r: usize, c: usize| &flipped.rgb[(r * w + c) * 3..(r * w + c) * 3 + 3];
            for r in 0..h {
                for c in 0..w {
                    let i = (r * w + c) * 3;
                    let d = (0..3)
                        .map(|k| flipped.rgb[i + k].abs_diff(mirrored.rgb[i + k]))
                        .max()
                        .unwrap();
                    if d == 0 {
                        continue;
                    }
                    max = max.max(d);
                    differing += 1;
                    let at_edge = (r.saturating_sub(1)..(r + 2).min(h))
                        .flat_map(|rr| {
                            (c.saturating_sub(1)..(c + 2).min(w)).map(move |cc| (rr, cc))
                        })
                        .any(|(rr, cc)| px(rr, cc) != px(r, c));
                    inside += usize::from(!at_edge);
                }
            }
        }
        (max, differing, inside)
    }

    #[test]
    fn the_mirrored_state_renders_as_the_flipped_frame_up_to_edge_rounding() {
        let states = seeded_states();
        for (width, height) in [(64, 64), (224, 224), (96, 72)] {
            let (max, differing, inside) = render_difference(width, height, &states, mirror_state);
            eprintln!(
                "{width}x{height}, {} frames: {differing} of {} pixels differ, by at most {max} \
                 in a channel, {inside} away from an edge",
                states.len(),
                states.len() * (width * height) as usize
            );
            assert!(
                max <= MAX_EDGE_ROUNDING,
                "{width}x{height}: a channel differs by {max}"
            );
            assert_eq!(
                inside, 0,
                "{width}x{height}: pixels away from every edge differ"
            );
        }
    }

    #[test]
    fn only_yaw_pi_minus_theta_maps_moon_star_and_pentagon_onto_themselves() {
        // yaw -> -yaw is right for a shape symmetric about its local x axis: only the square.
        let states = seeded_states();
        let blocks = TabletopConfig::default().block_set.blocks();
        for shape in [Shape::Moon, Shape::Star, Shape::Pentagon, Shape::Cube] {
            let other = |state: &SimState| {
                let mut m = mirror_state(state);
                for ((b, s), original) in blocks.iter().zip(&mut m.blocks).zip(&state.blocks) {
                    if b.shape() == shape {
                        s.rotation = Rot2 {
                            re: original.rotation.re,
                            im: -original.rotation.im,
                        };
                    }
                }
                m
            };
            let (max, _, _) = render_difference(224, 224, &states, other);
            if shape == Shape::Cube {
                assert!(max <= MAX_EDGE_ROUNDING, "the square mirrors either way");
            } else {
                assert!(
                    max > 150,
                    "{shape:?} with yaw -> -yaw still looks mirrored ({max})"
                );
            }
        }
    }

    #[test]
    fn each_mirrored_action_replays_to_the_next_mirrored_state_within_a_millimetre() {
        let mut original = Tabletop::new(TabletopConfig::default()).unwrap();
        let mut replay = Tabletop::new(TabletopConfig::default()).unwrap();
        let (mut worst, mut steps) = (0.0f32, 0usize);
        for family in Family::ALL {
            for k in 0..EPISODES_PER_FAMILY {
                let seed = 1_000 * (family as u64 + 1) + k;
                let episode = record(&mut original, family, seed);
                let mut mirrored = mirror_episode(&episode.start);
                for (t, action) in episode.actions.iter().enumerate() {
                    mirrored.sim = mirror_state(&episode.states[t]);
                    mirrored.steps = t;
                    replay.restore(&mirrored);
                    replay.advance(mirror_action(*action));
                    let want = mirror_state(&episode.states[t + 1]);
                    let got = replay.scene().state;
                    assert_eq!(got.effector, want.effector, "{family} seed {seed} step {t}");
                    for (g, w) in got.blocks.iter().zip(&want.blocks) {
                        let off = g.position.distance(w.position);
                        assert!(
                            off < 1e-3,
                            "{family} seed {seed} step {t}: a block lands {:.3} mm off",
                            off * 1e3
                        );
                        worst = worst.max(off);
                    }
                    steps += 1;
                }
            }
        }
        eprintln!(
            "{steps} mirrored steps: a block lands at most {:.4} mm off",
            worst * 1e3
        );
    }

    #[test]
    fn mirrored_actions_replayed_from_the_mirrored_start_move_the_effector_exactly() {
        // Open loop, the blocks drift apart from the mirrored record wherever rapier's
        // solver order splits a push between two convex pieces differently (see the
        // module docs); the effector's path is pure arithmetic and stays exact.
        let mut original = Tabletop::new(TabletopConfig::default()).unwrap();
        let mut replay = Tabletop::new(TabletopConfig::default()).unwrap();
        let mut drift = Vec::new();
        for family in Family::ALL {
            for k in 0..EPISODES_PER_FAMILY {
                let seed = 1_000 * (family as u64 + 1) + k;
                let episode = record(&mut original, family, seed);
                replay.restore(&mirror_episode(&episode.start));
                let mut worst = 0.0f32;
                for (t, action) in episode.actions.iter().enumerate() {
                    replay.advance(mirror_action(*action));
                    let want = mirror_state(&episode.states[t + 1]);
                    let got = replay.scene().state;
                    assert_eq!(got.effector, want.effector, "{family} seed {seed} step {t}");
                    for (g, w) in got.blocks.iter().zip(&want.blocks) {
                        worst = worst.max(g.position.distance(w.position));
                    }
                }
                drift.push(worst * 1e3);
            }
        }
        drift.sort_by(f32::total_cmp);
        eprintln!("open-loop block drift per episode, mm: {drift:.4?}");
    }

    #[test]
    fn mirrored_tasks_give_the_original_verdict_on_every_mirrored_state() {
        let mut env = Tabletop::new(TabletopConfig::default()).unwrap();
        for family in Family::ALL {
            for k in 0..EPISODES_PER_FAMILY {
                let seed = 1_000 * (family as u64 + 1) + k;
                let episode = record(&mut env, family, seed);
                let blocks = env.blocks();
                let (task, start) = (&episode.start.task, &episode.start.start);
                let mirrored = mirror_episode(&episode.start);
                let verdict = |task: &Task, state: &SimState, start: &SimState| {
                    task.success(&Scene::new(blocks, state), &Scene::new(blocks, start))
                };
                for state in &episode.states {
                    assert_eq!(
                        verdict(task, state, start),
                        verdict(&mirrored.task, &mirror_state(state), &mirrored.start),
                        "{family} seed {seed}"
                    );
                }
                let last = mirror_state(episode.states.last().unwrap());
                assert_eq!(
                    verdict(&mirrored.task, &last, &mirrored.start),
                    episode.success,
                    "{family} seed {seed}"
                );
            }
        }
    }

    #[test]
    fn the_mirrored_episode_keeps_the_generators_instruction_form() {
        let mut env = Tabletop::new(TabletopConfig::default()).unwrap();
        for family in Family::ALL {
            for seed in 0..EPISODES_PER_FAMILY {
                env.reset(seed, TaskSpec::Family(family)).unwrap();
                let episode = env.save();
                let mirrored = mirror_episode(&episode);
                let said = sentences(&mirrored.task, env.blocks(), 20_000, seed);
                assert!(
                    said.contains(&mirrored.instruction),
                    "'{}' is never said for {:?}",
                    mirrored.instruction,
                    mirrored.task
                );
                // The mirrored start is a valid start for the mirrored task.
                assert!(
                    mirrored
                        .task
                        .valid_start(&Scene::new(env.blocks(), &mirrored.start)),
                    "{family} seed {seed}"
                );
            }
        }
    }
}
