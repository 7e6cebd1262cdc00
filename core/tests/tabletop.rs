//! The tabletop environment as a user of `groot-core` drives it.

use groot_core::env::Environment;
use groot_core::env::tabletop::blocks::{Block, BlockSet};
use groot_core::env::tabletop::board::{Rect, X_MIN, Y_MAX};
use groot_core::env::tabletop::physics::{BlockState, SimState};
use groot_core::env::tabletop::reset::{BLOCK_CLEARANCE, BLOCK_DISTANCE, EFFECTOR_DISTANCE};
use groot_core::env::tabletop::tasks::{BlockToBlock, Family, Objective, Task};
use groot_core::env::tabletop::{MAX_ACTION, Tabletop, TabletopConfig, TabletopState, TaskSpec};
use rand::{Rng, SeedableRng};
use rapier2d::glamx::Vec2;

fn env() -> Tabletop {
    Tabletop::new(TabletopConfig::default()).unwrap()
}

fn random_actions(seed: u64, n: usize) -> Vec<[f32; 2]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| [rng.random_range(-0.04..0.04), rng.random_range(-0.04..0.04)])
        .collect()
}

/// Puts the episode's table in a hand-made state.
fn place(env: &mut Tabletop, edit: impl FnOnce(&mut SimState)) {
    let mut state: TabletopState = env.save();
    edit(&mut state.sim);
    state.start = state.sim.clone();
    env.restore(&state);
}

/// Every block in a row along the bottom of the reset area, out of the way.
fn line_up(s: &mut SimState) {
    for (k, b) in s.blocks.iter_mut().enumerate() {
        *b = BlockState::at_rest(Vec2::new(0.52, -0.2 + 0.06 * k as f32), 0.0);
    }
}

#[test]
fn same_seed_and_actions_give_the_same_frames_bit_for_bit() {
    let (mut a, mut b) = (env(), env());
    for family in Family::ALL {
        assert_eq!(
            a.reset(41, TaskSpec::Family(family)).unwrap(),
            b.reset(41, TaskSpec::Family(family)).unwrap()
        );
        assert_eq!(a.instruction(), b.instruction());
        for action in random_actions(3, 60) {
            let (ta, tb) = (a.step(&action), b.step(&action));
            assert_eq!(ta.observation, tb.observation);
            assert_eq!(a.scene().state.to_flat(), b.scene().state.to_flat());
        }
    }
}

#[test]
fn different_seeds_give_different_layouts() {
    let mut e = env();
    let first = e.reset(1, TaskSpec::Family(Family::Separate)).unwrap();
    let second = e.reset(2, TaskSpec::Family(Family::Separate)).unwrap();
    assert_ne!(first, second);
}

#[test]
fn restoring_a_snapshot_continues_exactly_as_the_original() {
    let mut e = env();
    e.reset(9, TaskSpec::Family(Family::BlockToBlock)).unwrap();
    for action in random_actions(1, 15) {
        e.step(&action);
    }
    let snapshot = e.save();
    let later = random_actions(2, 30);
    let original: Vec<_> = later
        .iter()
        .map(|a| (e.step(a).observation, e.scene().state.to_flat()))
        .collect();
    e.reset(10, TaskSpec::Family(Family::Separate)).unwrap();
    e.restore(&snapshot);
    let replayed: Vec<_> = later
        .iter()
        .map(|a| (e.step(a).observation, e.scene().state.to_flat()))
        .collect();
    assert_eq!(original, replayed);
}

#[test]
fn resets_honour_language_table_constraints() {
    let mut e = env();
    for seed in 0..200 {
        let family = Family::ALL[seed as usize % 5];
        e.reset(seed, TaskSpec::Family(family)).unwrap();
        let scene = e.scene();
        assert!(Rect::RESET.contains(scene.effector()), "seed {seed}");
        let blocks = &scene.state.blocks;
        assert_eq!(blocks.len(), 8);
        // Distances are Language Table's, between block translations (Scene::position).
        let positions: Vec<Vec2> = scene.positions().map(|(_, p)| p).collect();
        for (i, a) in blocks.iter().enumerate() {
            assert!(
                Rect::RESET.contains(a.position),
                "seed {seed}: block {i} outside"
            );
            assert!(
                positions[i].distance(scene.effector()) > EFFECTOR_DISTANCE,
                "seed {seed}"
            );
            assert_eq!((a.linvel, a.angvel), (Vec2::ZERO, 0.0));
            for b in &positions[i + 1..] {
                assert!(positions[i].distance(*b) > BLOCK_DISTANCE, "seed {seed}");
            }
        }
        // Language Table's separate reset keeps starts that are already solved.
        if family != Family::Separate {
            assert!(!e.success(), "seed {seed}: {family} starts solved");
        }
        assert_eq!(e.task().family(), family);
        assert!(!e.instruction().is_empty());
    }
}

#[test]
fn some_separate_resets_start_solved_as_in_language_table() {
    let mut e = env();
    let solved = (0..400).find(|seed| {
        e.reset(*seed, TaskSpec::Family(Family::Separate)).unwrap();
        e.success()
    });
    assert!(solved.is_some(), "no separate reset in 400 starts solved");
}

#[test]
fn reset_blocks_never_overlap() {
    let e = env();
    let physics = groot_core::env::tabletop::physics::Physics::new(&Block::ALL);
    let mut e = e;
    for seed in 0..100 {
        e.reset(seed, TaskSpec::Family(Family::BlockToBlock))
            .unwrap();
        let blocks = &e.scene().state.blocks;
        for i in 0..blocks.len() {
            for j in i + 1..blocks.len() {
                assert!(
                    physics.clearance(i, &blocks[i], j, &blocks[j]) > BLOCK_CLEARANCE,
                    "seed {seed}: {i} and {j}"
                );
            }
        }
    }
}

#[test]
fn actions_move_the_effector_at_most_a_tenth_of_a_metre_per_axis() {
    let mut e = env();
    e.reset(5, TaskSpec::Family(Family::BlockToBlock)).unwrap();
    place(&mut e, |s| {
        line_up(s);
        s.effector = Vec2::new(0.375, 0.0);
    });
    e.advance([0.5, -0.02]);
    let moved = e.scene().effector() - Vec2::new(0.375, 0.0);
    assert!(
        (moved - Vec2::new(MAX_ACTION, -0.02)).length() < 1e-6,
        "{moved}"
    );
    e.advance([f32::NAN, 0.0]);
    assert!(e.scene().effector().is_finite());
}

#[test]
fn the_effector_never_leaves_the_board() {
    let mut e = env();
    e.reset(6, TaskSpec::Family(Family::BlockToBlock)).unwrap();
    for _ in 0..10 {
        e.advance([-0.1, 0.1]);
    }
    let p = e.scene().effector();
    assert!((p - Vec2::new(X_MIN, Y_MAX)).length() < 1e-6, "{p}");
}

#[test]
fn the_effector_pushes_what_it_runs_into_without_passing_through() {
    let mut e = env();
    e.reset(7, TaskSpec::Family(Family::BlockToBlock)).unwrap();
    // The red moon lying with its thin side (0.0257 m) across the effector's path, every
    // other block far away; the effector charges at the largest action.
    place(&mut e, |s| {
        line_up(s);
        s.blocks[0] = BlockState::at_rest(Vec2::new(0.3, 0.0), 0.0);
        s.effector = Vec2::new(0.3, -0.1);
    });
    for _ in 0..2 {
        e.advance([0.0, MAX_ACTION]);
    }
    let (moon, tip) = (e.scene().position(Block::RedMoon), e.scene().effector());
    assert!(
        moon.y > 0.1 - 0.001,
        "the moon was not pushed ahead: {moon}"
    );
    assert!(
        moon.y > tip.y,
        "the effector went through the moon: {moon} {tip}"
    );
}

#[test]
fn walls_keep_pushed_blocks_on_the_board() {
    let mut e = env();
    e.reset(8, TaskSpec::Family(Family::BlockToBlock)).unwrap();
    place(&mut e, |s| {
        line_up(s);
        s.blocks[3] = BlockState::at_rest(Vec2::new(0.3, 0.2), 0.3);
        s.effector = Vec2::new(0.3, 0.14);
    });
    for _ in 0..10 {
        e.advance([0.0, 0.03]);
    }
    let cube = e.scene().position(Block::BlueCube);
    assert!(Rect::BOARD.contains(cube), "{cube}");
    assert!(
        cube.y > 0.26,
        "the cube should be pressed against the right wall: {cube}"
    );
}

#[test]
fn distance_to_goal_shrinks_as_the_oracle_pushes() {
    use groot_core::env::tabletop::oracle::{Oracle, OracleConfig, run_episode};
    let mut e = env();
    e.reset(12, TaskSpec::Family(Family::BlockToAbsoluteLocation))
        .unwrap();
    let before = e.distance_to_goal();
    let (success, _) = run_episode(&mut e, &mut Oracle::new(OracleConfig::default(), 1));
    assert!(success);
    let task = e.task().clone();
    let after = e.distance_to_goal();
    assert!(after < before, "{before} -> {after}");
    let Task::BlockToAbsoluteLocation(t) = task else {
        unreachable!()
    };
    assert!(after < t.location.radius());
}

#[test]
fn an_exact_task_resets_to_that_task() {
    let mut e = env();
    let task = Task::BlockToBlock(BlockToBlock {
        block: Block::YellowStar,
        target: Block::BlueMoon,
    });
    for seed in 0..5 {
        e.reset(seed, TaskSpec::Exact(task.clone())).unwrap();
        assert_eq!(e.task(), &task);
        assert!(e.instruction().contains("yellow star") && e.instruction().contains("blue moon"));
        assert!(task.valid_start(&e.scene()));
    }
}

#[test]
fn an_exact_task_naming_a_block_off_the_table_is_an_error() {
    let mut e = Tabletop::new(TabletopConfig {
        block_set: BlockSet::Four,
        ..TabletopConfig::default()
    })
    .unwrap();
    let task = Task::BlockToBlock(BlockToBlock {
        block: Block::YellowStar,
        target: Block::BlueCube,
    });
    let err = format!("{:#}", e.reset(0, TaskSpec::Exact(task)).unwrap_err());
    assert!(
        err.contains("yellow star") && err.contains("not on the table"),
        "{err}"
    );
}

#[test]
fn four_blocks_are_sometimes_called_by_colour_or_shape_alone() {
    let mut e = Tabletop::new(TabletopConfig {
        block_set: BlockSet::Four,
        ..TabletopConfig::default()
    })
    .unwrap();
    let short = (0..40).any(|seed| {
        e.reset(seed, TaskSpec::Family(Family::BlockToAbsoluteLocation))
            .unwrap();
        let text = e.instruction();
        text.contains(" block ") || !Block::ALL.iter().any(|b| text.contains(&b.full_name()))
    });
    assert!(short);
}

#[test]
fn frames_have_the_configured_size_and_show_the_blocks() {
    let mut e = Tabletop::new(TabletopConfig {
        width: 48,
        height: 40,
        ..TabletopConfig::default()
    })
    .unwrap();
    let frame = e.reset(3, TaskSpec::Family(Family::Separate)).unwrap();
    assert_eq!(
        (frame.width, frame.height, frame.rgb.len()),
        (48, 40, 48 * 40 * 3)
    );
    let board = frame.rgb.chunks(3).filter(|p| *p == [51, 51, 51]).count();
    let pixels = 48 * 40;
    assert!(
        board > pixels / 2 && board < pixels,
        "{board} of {pixels} pixels are bare board"
    );
    // Red (1, .4, .4) appears where the red blocks are.
    assert!(frame.rgb.chunks(3).any(|p| p == [255, 102, 102]));
}
