//! The weak-supervision split: which episodes keep their instruction.
//!
//! Every episode gets a rank within its family from a seeded shuffle; at label fraction `f`
//! the first `round(f * n)` ranks of each family are labeled. Labels are hidden, never
//! deleted, so one dataset serves every fraction, every family keeps the same fraction, and
//! the labeled set at a smaller fraction is contained in the set at a larger one.

use crate::env::tabletop::tasks::Family;
use anyhow::ensure;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// Each episode's rank within its family, from a shuffle seeded by `seed`.
pub fn label_ranks(families: &[Family], seed: u64) -> Vec<usize> {
    let mut ranks = vec![0; families.len()];
    for family in Family::ALL {
        let mut members: Vec<usize> = (0..families.len())
            .filter(|i| families[*i] == family)
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(
            seed ^ (family as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        members.shuffle(&mut rng);
        for (rank, episode) in members.into_iter().enumerate() {
            ranks[episode] = rank;
        }
    }
    ranks
}

/// How many of a family's `episodes` are labeled at `fraction`.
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

/// The labeled flag of each episode at `fraction`, given families and ranks.
pub fn labeled_flags(families: &[Family], ranks: &[usize], fraction: f64) -> Vec<bool> {
    let counts: Vec<usize> = Family::ALL
        .iter()
        .map(|f| labeled_count(families.iter().filter(|g| *g == f).count(), fraction))
        .collect();
    families
        .iter()
        .zip(ranks)
        .map(|(f, r)| *r < counts[*f as usize])
        .collect()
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
        let flags = labeled_flags(&fams, &ranks, 0.25);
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
        let small = labeled_flags(&fams, &ranks, 0.2);
        let large = labeled_flags(&fams, &ranks, 0.8);
        assert!(small.iter().zip(&large).all(|(s, l)| !s || *l));
        assert!(labeled_flags(&fams, &ranks, 0.0).iter().all(|l| !l));
        assert!(labeled_flags(&fams, &ranks, 1.0).iter().all(|l| *l));
    }

    #[test]
    fn ranks_depend_on_the_seed_and_only_on_it() {
        let fams = families(40);
        assert_eq!(label_ranks(&fams, 5), label_ranks(&fams, 5));
        assert_ne!(label_ranks(&fams, 5), label_ranks(&fams, 6));
    }

    #[test]
    fn fractions_outside_zero_one_are_refused() {
        assert!(check_fraction(-0.1).is_err());
        assert!(check_fraction(1.01).is_err());
        assert!(check_fraction(f64::NAN).is_err());
        assert_eq!(check_fraction(0.5).unwrap(), 0.5);
    }
}
