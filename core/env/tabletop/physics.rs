//! The physics world: blocks as dynamic rigid bodies on a frictional table, the effector as
//! a kinematic cylinder, simulated with rapier2d.
//!
//! One control step is a pure function of the [`SimState`] and the effector's target: the
//! rapier world is built afresh from the state at the start of every step. Contact caches,
//! warm-start impulses and broad-phase pairs therefore never carry over between steps, so a
//! restored state continues exactly as the original did, bit for bit.
//!
//! Invisible walls line the board (Language Table's `add_invisible_walls` option): without
//! them a block pushed past an edge leaves the top-down frame, and the policy with it.

use super::blocks::Block;
use rapier2d::glamx::{Rot2, Vec2};
use rapier2d::prelude::*;

/// Control steps per second (Language Table's 10 Hz).
pub const CONTROL_HZ: f32 = 10.0;
/// Seconds per control step.
pub const CONTROL_PERIOD: f32 = 1.0 / CONTROL_HZ;
/// Radius of the cylindrical end effector, metres.
pub const EFFECTOR_RADIUS: f32 = 0.0127;
/// Fewest physics substeps per control step.
const MIN_SUBSTEPS: usize = 3;
/// The effector moves at most this far per substep, so it cannot tunnel through a block.
const MAX_TRAVEL_PER_SUBSTEP: f32 = 0.006;
/// Table friction, as viscous damping of blocks' linear velocity (1/s).
const LINEAR_DAMPING: f32 = 15.0;
/// Table friction, as viscous damping of blocks' angular velocity (1/s).
const ANGULAR_DAMPING: f32 = 15.0;
/// Coulomb friction between blocks and between a block and the effector.
const CONTACT_FRICTION: f32 = 0.4;
/// Areal density of the blocks (kg/m^2); only ratios between blocks matter.
const BLOCK_DENSITY: f32 = 20.0;

/// Pose and velocity of one block, exactly as the physics engine holds them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockState {
    /// Centre of the block's bounding box, metres.
    pub position: Vec2,
    /// Rotation as the unit complex number (cos yaw, sin yaw).
    pub rotation: Rot2,
    /// Linear velocity, m/s.
    pub linvel: Vec2,
    /// Angular velocity, rad/s.
    pub angvel: f32,
}

/// Everything the next control step depends on.
#[derive(Clone, Debug, PartialEq)]
pub struct SimState {
    /// One entry per block on the table, in the block set's order.
    pub blocks: Vec<BlockState>,
    /// Effector position, metres (it always ends a step on its target).
    pub effector: Vec2,
}

/// Floats per block in [`SimState::to_flat`].
pub const BLOCK_STATE_LEN: usize = 7;

impl BlockState {
    /// A block at rest.
    pub fn at_rest(position: Vec2, yaw: f32) -> Self {
        Self {
            position,
            rotation: Rot2::from_angle(yaw),
            linvel: Vec2::ZERO,
            angvel: 0.0,
        }
    }

    /// Yaw in radians, in (-pi, pi].
    pub fn yaw(&self) -> f32 {
        self.rotation.angle()
    }

    /// Maps a point from the block's frame to the board.
    pub fn to_world(&self, local: Vec2) -> Vec2 {
        self.position + self.rotation.transform_vector(local)
    }
}

impl SimState {
    /// The block that moved most from `start` to this state, and how far (metres); None
    /// when there are no blocks.
    pub fn most_moved_since(&self, start: &SimState) -> Option<(usize, f32)> {
        start
            .blocks
            .iter()
            .zip(&self.blocks)
            .map(|(a, b)| a.position.distance(b.position))
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Flattens to `[effector x, y, then per block x, y, cos, sin, vx, vy, w]`, the layout
    /// datasets store per step.
    pub fn to_flat(&self) -> Vec<f32> {
        let mut out = vec![self.effector.x, self.effector.y];
        for b in &self.blocks {
            out.extend_from_slice(&[
                b.position.x,
                b.position.y,
                b.rotation.re,
                b.rotation.im,
                b.linvel.x,
                b.linvel.y,
                b.angvel,
            ]);
        }
        out
    }

    /// Inverse of [`SimState::to_flat`].
    pub fn from_flat(flat: &[f32]) -> anyhow::Result<Self> {
        anyhow::ensure!(
            flat.len() >= 2 && (flat.len() - 2).is_multiple_of(BLOCK_STATE_LEN),
            "a simulator state has 2 + {BLOCK_STATE_LEN} x blocks floats, got {}",
            flat.len()
        );
        let blocks = flat[2..]
            .chunks_exact(BLOCK_STATE_LEN)
            .map(|c| BlockState {
                position: Vec2::new(c[0], c[1]),
                rotation: Rot2 { re: c[2], im: c[3] },
                linvel: Vec2::new(c[4], c[5]),
                angvel: c[6],
            })
            .collect();
        Ok(Self {
            blocks,
            effector: Vec2::new(flat[0], flat[1]),
        })
    }

    /// Floats in [`SimState::to_flat`] for `blocks` blocks.
    pub fn flat_len(blocks: usize) -> usize {
        2 + BLOCK_STATE_LEN * blocks
    }
}

/// The engine, with the collision shapes of the blocks built once.
pub struct Physics {
    shapes: Vec<SharedShape>,
    /// Each block's collider, mass properties included, cloned into every step's world.
    colliders: Vec<Collider>,
    /// The walls and the effector's tip, likewise.
    walls: [(Vec2, Collider); 4],
    tip: Collider,
    pipeline: PhysicsPipeline,
}

impl Physics {
    /// Collision shapes for `blocks`: one compound of convex pieces each.
    pub fn new(blocks: &[Block]) -> Self {
        let shapes: Vec<SharedShape> = blocks.iter().map(|b| block_shape(*b)).collect();
        let colliders = shapes
            .iter()
            .map(|shape| {
                let mass = shape.mass_properties(BLOCK_DENSITY);
                ColliderBuilder::new(shape.clone())
                    .mass_properties(mass)
                    .friction(CONTACT_FRICTION)
                    .restitution(0.0)
                    .build()
            })
            .collect();
        Self {
            shapes,
            colliders,
            walls: walls().map(|(at, wall)| (at, wall.build())),
            tip: ColliderBuilder::ball(EFFECTOR_RADIUS)
                .friction(CONTACT_FRICTION)
                .build(),
            pipeline: PhysicsPipeline::new(),
        }
    }

    /// Moves the effector in a straight line to `target` over one control step, pushing
    /// whatever it meets, and returns the state at the end of the step.
    pub fn advance(&mut self, state: &SimState, target: Vec2) -> SimState {
        assert_eq!(
            state.blocks.len(),
            self.shapes.len(),
            "state has the wrong block count"
        );
        let substeps = substeps_for(target - state.effector);
        let mut world = self.build_world(state, substeps);
        let (effector, bodies) = (world.effector, world.bodies.clone());
        for k in 1..=substeps {
            let t = k as f32 / substeps as f32;
            let p = state.effector.lerp(target, t);
            world.physics.bodies[effector].set_next_kinematic_translation(p);
            let w = &mut world.physics;
            self.pipeline.step(
                Vector::ZERO,
                &w.integration_parameters,
                &mut w.islands,
                &mut w.broad_phase,
                &mut w.narrow_phase,
                &mut w.bodies,
                &mut w.colliders,
                &mut w.impulse_joints,
                &mut w.multibody_joints,
                &mut w.soft_bodies,
                &mut w.ccd_solver,
                &(),
                &(),
            );
        }
        let read = |h: RigidBodyHandle| {
            let rb = &world.physics.bodies[h];
            BlockState {
                position: rb.translation(),
                rotation: *rb.rotation(),
                linvel: rb.linvel(),
                angvel: rb.angvel(),
            }
        };
        SimState {
            blocks: bodies.into_iter().map(read).collect(),
            effector: target,
        }
    }

    /// Gap between the outlines of blocks `a` and `b` (by index) at the given poses; zero
    /// when they touch or overlap.
    pub fn clearance(&self, a: usize, pose_a: &BlockState, b: usize, pose_b: &BlockState) -> f32 {
        let pose = |s: &BlockState| Pose::from_parts(s.position, s.rotation);
        rapier2d::parry::query::distance(
            &pose(pose_a),
            self.shapes[a].as_ref(),
            &pose(pose_b),
            self.shapes[b].as_ref(),
        )
        .map(|d| d.distance)
        .expect("parry measures distances between compounds of convex polygons")
    }

    fn build_world(&self, state: &SimState, substeps: usize) -> World {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::ZERO;
        let p = &mut physics.integration_parameters;
        p.dt = CONTROL_PERIOD / substeps as f32;
        p.length_unit = 0.1;
        p.contact_recycling = false;
        let mut bodies = Vec::with_capacity(state.blocks.len());
        for (block, collider) in state.blocks.iter().zip(&self.colliders) {
            let body = RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(block.position, block.rotation))
                .linvel(block.linvel)
                .angvel(block.angvel)
                .linear_damping(LINEAR_DAMPING)
                .angular_damping(ANGULAR_DAMPING)
                .can_sleep(false);
            bodies.push(physics.insert(body, collider.clone()).0);
        }
        for (at, wall) in &self.walls {
            physics.insert(RigidBodyBuilder::fixed().translation(*at), wall.clone());
        }
        let effector = RigidBodyBuilder::kinematic_position_based().translation(state.effector);
        let effector = physics.insert(effector, self.tip.clone()).0;
        World {
            physics,
            bodies,
            effector,
        }
    }
}

struct World {
    physics: PhysicsWorld,
    bodies: Vec<RigidBodyHandle>,
    effector: RigidBodyHandle,
}

/// Thickness of the walls around the board, metres.
const WALL_THICKNESS: f32 = 0.05;

/// Four slabs whose inner faces are the board's edges.
fn walls() -> [(Vec2, ColliderBuilder); 4] {
    let board = super::board::Rect::BOARD;
    let (centre, half) = (board.center(), board.size() * 0.5);
    let t = WALL_THICKNESS * 0.5;
    let slab = |hx: f32, hy: f32| ColliderBuilder::cuboid(hx, hy).friction(CONTACT_FRICTION);
    [
        (
            Vec2::new(board.min.x - t, centre.y),
            slab(t, half.y + 2.0 * t),
        ),
        (
            Vec2::new(board.max.x + t, centre.y),
            slab(t, half.y + 2.0 * t),
        ),
        (
            Vec2::new(centre.x, board.min.y - t),
            slab(half.x + 2.0 * t, t),
        ),
        (
            Vec2::new(centre.x, board.max.y + t),
            slab(half.x + 2.0 * t, t),
        ),
    ]
}

/// Enough substeps that the effector travels at most [`MAX_TRAVEL_PER_SUBSTEP`] in each.
fn substeps_for(travel: Vec2) -> usize {
    let needed = (travel.length() / MAX_TRAVEL_PER_SUBSTEP).ceil() as usize;
    needed.max(MIN_SUBSTEPS)
}

fn block_shape(block: Block) -> SharedShape {
    let pieces: Vec<_> = block
        .shape()
        .convex_pieces()
        .into_iter()
        .map(|piece| {
            let convex = SharedShape::convex_polyline(piece)
                .expect("block pieces are convex polygons with at least three vertices");
            (Pose::IDENTITY, convex)
        })
        .collect();
    SharedShape::compound(pieces)
}
