//! Language Table's instruction vocabulary, shared by the task families.

use super::blocks::Block;
use rand::Rng;
use rand::seq::IndexedRandom;

/// Verbs that open most instructions ("push the red moon ...").
pub const PUSH_VERBS: [&str; 4] = ["push the", "move the", "slide the", "put the"];

/// Picks one of `options` uniformly.
pub fn pick<'a, R: Rng + ?Sized>(options: &[&'a str], rng: &mut R) -> &'a str {
    options.choose(rng).expect("vocabularies are never empty")
}

/// The ways a block may be called on this table: "<colour> block" when its colour is unique
/// on the table, "<shape>" when its shape is, and always "<colour> <shape>".
pub fn block_names(block: Block, on_table: &[Block]) -> Vec<String> {
    let mut names = Vec::with_capacity(3);
    let colour = block.colour();
    if on_table.iter().filter(|b| b.colour() == colour).count() == 1 {
        names.push(format!("{} block", colour.name()));
    }
    let shape = block.shape();
    if on_table.iter().filter(|b| b.shape() == shape).count() == 1 {
        names.push(shape.name().to_string());
    }
    names.push(block.full_name());
    names
}

/// One of [`block_names`], uniformly.
pub fn block_name<R: Rng + ?Sized>(block: Block, on_table: &[Block], rng: &mut R) -> String {
    let mut names = block_names(block, on_table);
    let k = rng.random_range(0..names.len());
    names.swap_remove(k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::tabletop::blocks::BlockSet;

    #[test]
    fn eight_blocks_are_always_named_by_colour_and_shape() {
        for block in Block::ALL {
            assert_eq!(
                block_names(block, BlockSet::Eight.blocks()),
                [block.full_name()]
            );
        }
    }

    #[test]
    fn unique_colour_or_shape_gives_shorter_names() {
        let names = block_names(Block::RedMoon, BlockSet::Four.blocks());
        assert_eq!(names, ["red block", "moon", "red moon"]);
        // Colour unique but shape shared: the blue moon beside a red moon.
        let table = [Block::RedMoon, Block::BlueMoon, Block::GreenCube];
        assert_eq!(
            block_names(Block::BlueMoon, &table),
            ["blue block", "blue moon"]
        );
        assert_eq!(
            block_names(Block::GreenCube, &table),
            ["green block", "cube", "green cube"]
        );
        // Shape unique but colour shared.
        let table = [Block::RedMoon, Block::RedPentagon];
        assert_eq!(
            block_names(Block::RedPentagon, &table),
            ["pentagon", "red pentagon"]
        );
    }
}
