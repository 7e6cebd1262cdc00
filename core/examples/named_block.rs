//! How often the block an agent moves most (by more than 2 cm) is the one its task names,
//! on 40 evaluation episodes per family (seed 0), under the task's sentence and under the
//! prior (no instruction). A block picked at random would be the named one 1 time in 8.
//!
//! `cargo run --release -p groot-core --example named_block -- RUN`

use groot_core::env::Environment;
use groot_core::env::tabletop::tasks::Family;
use groot_core::env::tabletop::{Tabletop, TabletopConfig, TaskSpec};
use groot_core::eval::{MOVED, eval_seed, moved_the_named_block, rollout};
use groot_core::model::Agent;

/// Episodes per family.
const EPISODES: usize = 40;

fn main() -> anyhow::Result<()> {
    let run = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: named_block RUN"))?;
    let mut agent = Agent::load(std::path::Path::new(&run))?;
    for family in Family::ALL {
        let mut counts = [[0usize; 2]; 2]; // [text, none] x [moved a block, moved the named one]
        for i in 0..EPISODES {
            for (c, none) in [(0, false), (1, true)] {
                let (moved, named) = episode(&mut agent, family, i, none)?;
                counts[c][0] += usize::from(moved);
                counts[c][1] += usize::from(moved && named);
            }
        }
        let [text, none] = counts;
        println!(
            "{family}: text moved a block {}/{EPISODES}, the named one {}/{EPISODES}; none moved {}/{EPISODES}, the named one {}/{EPISODES}",
            text[0], text[1], none[0], none[1]
        );
    }
    Ok(())
}

/// Rolls evaluation episode `i` of `family` out under its sentence (or the prior with
/// `none`): whether a block moved, and whether the one moved most is the named one.
fn episode(
    agent: &mut Agent,
    family: Family,
    i: usize,
    none: bool,
) -> anyhow::Result<(bool, bool)> {
    let mut env = Tabletop::new(TabletopConfig::default())?;
    let first = env.reset(eval_seed(0, family, i), TaskSpec::Family(family))?;
    let z = if none {
        agent.encode_prior(&first)?.mu
    } else {
        agent.encode_text(env.instruction())?.mu
    };
    rollout(agent, &mut env, first, &z, 200, false)?;
    let state = env.save();
    let moved = (state.sim.most_moved_since(&state.start)).is_some_and(|(_, by)| by > MOVED);
    Ok((moved, moved_the_named_block(&env)))
}
