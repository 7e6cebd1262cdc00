//! The weak-supervision split: which episodes keep their instruction.
//!
//! Each family's episodes are shuffled (seeded), then the families are dealt out in turn,
//! one episode each, to give every episode a rank; at label fraction `f` the first
//! `round(f * n)` ranks are labeled. Labels are hidden, never deleted, so one dataset serves
//! every fraction; the count is as close to `f * n` as it can be, every family's share is
//! within one episode of the others', and the labeled set at a smaller fraction is contained
//! in the set at a larger one.

use crate::env::tabletop::tasks::Family;
use crate::seed::derive;
use anyhow::ensure;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// Each episode's rank in the seeded, family-interleaved label order.
pub fn label_ranks(families: &[Family], seed: u64) -> Vec<usize> {
    let groups: Vec<u64> = families.iter().map(|f| *f as u64).collect();
    let all: Vec<u64> = Family::ALL.iter().map(|f| *f as u64).collect();
    group_ranks(&groups, &all, seed)
}

/// The same order over any grouping (Atari: the game): each group shuffled with a seed of
/// its own, then the groups, in the order `all` lists them, dealt out one episode each.
pub fn group_ranks(groups: &[u64], all: &[u64], seed: u64) -> Vec<usize> {
    assert!(
        groups.iter().all(|g| all.contains(g)),
        "every episode's group is listed"
    );
    let mut queues: Vec<Vec<usize>> = all
        .iter()
        .map(|group| {
            let mut members: Vec<usize> =
                (0..groups.len()).filter(|i| groups[*i] == *group).collect();
            members.shuffle(&mut ChaCha8Rng::seed_from_u64(derive(
                seed,
                SPLIT_STREAM,
                *group,
            )));
            members.reverse(); // popped from the back
            members
        })
        .collect();
    let mut ranks = vec![0; groups.len()];
    let mut rank = 0;
    while rank < groups.len() {
        for queue in &mut queues {
            if let Some(episode) = queue.pop() {
                ranks[episode] = rank;
                rank += 1;
            }
        }
    }
    ranks
}

/// Keeps the split's shuffles apart from every other use of the dataset seed.
const SPLIT_STREAM: u64 = 0x5EED_0F1A_BE15;

/// Keeps the held-out validation draw apart from every other use of the dataset seed.
const VALIDATION_STREAM: u64 = 0x7A11_DA7E;

/// The episodes held out for validation: `count` of `episodes` (at most a fifth of them),
/// drawn by the dataset's seed alone, so every run on one dataset holds out the same ones.
/// Episode seeds are distinct per index, so held-out layouts are disjoint from training's.
/// Returns (training, validation) indices, each ascending.
pub fn validation_split(episodes: usize, count: usize, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let count = count.min(episodes / 5);
    let mut order: Vec<usize> = (0..episodes).collect();
    order.sort_by_key(|&i| derive(seed, VALIDATION_STREAM, i as u64));
    let mut held: Vec<usize> = order[..count].to_vec();
    held.sort_unstable();
    let mut is_held = vec![false; episodes];
    held.iter().for_each(|&i| is_held[i] = true);
    let train = (0..episodes).filter(|&i| !is_held[i]).collect();
    (train, held)
}

/// How many of `episodes` are labeled at `fraction`.
pub fn labeled_count(episodes: usize, fraction: f64) -> usize {
    (fraction * episodes as f64).round() as usize
}

/// Checks a label fraction given on the command line or in a config.
pub fn check_fraction(fraction: f64) -> anyhow::Result<f64> {
    ensure!(
        (0.0..=1.0).contains(&fraction),
        "label fraction {fraction} is outside [0, 1]"
    );
    Ok(fraction)
}

/// The labeled flag of each episode at `fraction`, given its rank.
pub fn labeled_flags(ranks: &[usize], fraction: f64) -> Vec<bool> {
    let count = labeled_count(ranks.len(), fraction);
    ranks.iter().map(|r| *r < count).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn families(n: usize) -> Vec<Family> {
        (0..n).map(|i| Family::ALL[i % 5]).collect()
    }

    #[test]
    fn every_family_gets_the_same_fraction_of_labels() {
        let fams = families(100);
        let ranks = label_ranks(&fams, 3);
        let flags = labeled_flags(&ranks, 0.25);
        for family in Family::ALL {
            let labeled = fams
                .iter()
                .zip(&flags)
                .filter(|(f, l)| **f == family && **l)
                .count();
            assert_eq!(labeled, 5, "{family}");
        }
    }

    #[test]
    fn smaller_fractions_label_a_subset_of_larger_ones() {
        let fams = families(57);
        let ranks = label_ranks(&fams, 11);
        let small = labeled_flags(&ranks, 0.2);
        let large = labeled_flags(&ranks, 0.8);
        assert!(small.iter().zip(&large).all(|(s, l)| !s || *l));
        assert_eq!(small.iter().filter(|l| **l).count(), 11);
        assert!(labeled_flags(&ranks, 0.0).iter().all(|l| !l));
        assert!(labeled_flags(&ranks, 1.0).iter().all(|l| *l));
        let mut sorted = ranks.clone();
        sorted.sort();
        assert_eq!(sorted, (0..57).collect::<Vec<_>>());
    }

    #[test]
    fn family_shares_differ_by_at_most_one_episode() {
        let fams = families(10);
        let flags = labeled_flags(&label_ranks(&fams, 1), 0.6);
        let per_family: Vec<usize> = Family::ALL
            .iter()
            .map(|f| {
                fams.iter()
                    .zip(&flags)
                    .filter(|(g, l)| *g == f && **l)
                    .count()
            })
            .collect();
        assert_eq!(per_family.iter().sum::<usize>(), 6);
        assert!(per_family.iter().max().unwrap() - per_family.iter().min().unwrap() <= 1);
    }

    #[test]
    fn ranks_depend_on_the_seed_and_only_on_it() {
        let fams = families(40);
        assert_eq!(label_ranks(&fams, 5), label_ranks(&fams, 5));
        assert_ne!(label_ranks(&fams, 5), label_ranks(&fams, 6));
    }

    #[test]
    fn validation_episodes_are_disjoint_from_training_and_fixed_by_the_seed() {
        let (train, val) = validation_split(1000, 200, 7);
        assert_eq!(val.len(), 200);
        assert_eq!(train.len(), 800);
        assert!(val.iter().all(|v| train.binary_search(v).is_err()));
        assert_eq!(validation_split(1000, 200, 7), (train.clone(), val.clone()));
        assert_ne!(validation_split(1000, 200, 8).1, val);
        // Not simply the last or first episodes.
        assert!(val.iter().any(|&i| i < 500) && val.iter().any(|&i| i >= 500));
    }

    #[test]
    fn at_most_a_fifth_of_a_small_dataset_is_held_out() {
        assert_eq!(validation_split(20, 200, 0).1.len(), 4);
        assert_eq!(validation_split(4, 200, 0).1.len(), 0);
        assert_eq!(validation_split(10, 0, 0).0.len(), 10);
    }

    #[test]
    fn fractions_outside_zero_one_are_refused() {
        assert!(check_fraction(-0.1).is_err());
        assert!(check_fraction(1.01).is_err());
        assert!(check_fraction(f64::NAN).is_err());
        assert_eq!(check_fraction(0.5).unwrap(), 0.5);
    }
}
