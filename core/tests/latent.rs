//! t-SNE of latents keeps well-separated groups apart.

use groot_core::env::tabletop::tasks::Family;
use groot_core::latent::{LatentPoint, TsneOptions, knn_preservation, tsne};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn two_clusters() -> Vec<Vec<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..60)
        .map(|i| {
            let centre = if i < 30 { 0.0 } else { 10.0 };
            (0..8)
                .map(|_| centre + groot_core::seed::normal(&mut rng))
                .collect()
        })
        .collect()
}

#[test]
fn tsne_keeps_well_separated_clusters_apart() {
    let points = two_clusters();
    let options = TsneOptions {
        perplexity: 10.0,
        epochs: 500,
        ..TsneOptions::default()
    };
    let mut epochs = 0;
    let a = tsne(&points, options, |_| epochs += 1).unwrap();
    assert_eq!(epochs, 500, "progress sees every epoch");
    let centre = |r: std::ops::Range<usize>| {
        let n = r.len() as f32;
        r.fold([0.0f32; 2], |c, i| [c[0] + a[i][0] / n, c[1] + a[i][1] / n])
    };
    let (c0, c1) = (centre(0..30), centre(30..60));
    let spread = |r: std::ops::Range<usize>, c: [f32; 2]| {
        r.map(|i| ((a[i][0] - c[0]).powi(2) + (a[i][1] - c[1]).powi(2)).sqrt())
            .fold(0.0f32, f32::max)
    };
    let gap = ((c0[0] - c1[0]).powi(2) + (c0[1] - c1[1]).powi(2)).sqrt();
    assert!(
        gap > spread(0..30, c0) + spread(30..60, c1),
        "clusters overlap: gap {gap}"
    );
}

#[test]
fn a_perplexity_too_large_for_the_points_is_an_error() {
    let points = two_clusters();
    let e = tsne(
        &points,
        TsneOptions {
            perplexity: 50.0,
            ..TsneOptions::default()
        },
        |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("perplexity 50"), "{e}");
}

/// `n` points about 10 centres in 32-d, 8 apart on average; the cluster of point i is i % 10.
fn ten_clusters(n: usize) -> Vec<Vec<f32>> {
    groot_core::latent::ten_clusters(n, 32, 7)
}

#[test]
fn the_map_is_the_same_on_one_thread_and_on_two() {
    let points = ten_clusters(300);
    let options = TsneOptions {
        perplexity: 20.0,
        epochs: 200,
        ..TsneOptions::default()
    };
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| tsne(&points, options, |_| {}).unwrap())
    };
    assert!(on(1) == on(2), "the maps differ");
}

#[test]
fn the_map_keeps_clusters_and_neighbourhoods() {
    let points = ten_clusters(1000);
    let map = tsne(&points, TsneOptions::default(), |_| {}).unwrap();
    // Each point's nearest neighbour on the map is of its own cluster.
    let own = (0..map.len())
        .filter(|&i| {
            let d = |j: usize| (map[i][0] - map[j][0]).powi(2) + (map[i][1] - map[j][1]).powi(2);
            let nearest = (0..map.len())
                .filter(|&j| j != i)
                .min_by(|&a, &b| d(a).total_cmp(&d(b)))
                .unwrap();
            nearest % 10 == i % 10
        })
        .count();
    assert!(
        own >= 995,
        "{own} of 1000 points sit next to their own cluster"
    );
    let kept = knn_preservation(&points, &map, 10).unwrap();
    assert!(kept > 0.3, "kNN preservation {kept}");
}

fn point(
    episode: usize,
    family: Family,
    instruction: &str,
    video: bool,
    mu: [f32; 2],
) -> LatentPoint {
    LatentPoint {
        episode,
        family,
        instruction: instruction.into(),
        labeled: true,
        modality: if video { "video" } else { "text" }.into(),
        mu: mu.to_vec(),
    }
}

#[test]
fn alignment_counts_nearest_families_and_measures_own_against_other_sentences() {
    use groot_core::env::tabletop::tasks::Family::{BlockToBlock as B2b, Separate as Sep};
    let points = vec![
        // Video 0 sits on its own sentence; video 1 (a separate) sits nearest the
        // block-to-block sentence, 1 from it and 3 from its own.
        point(0, B2b, "push a to b", true, [0.0, 0.0]),
        point(1, Sep, "pull c apart", true, [10.0, 1.0]),
        point(0, B2b, "push a to b", false, [0.0, 0.0]),
        point(1, Sep, "pull c apart", false, [10.0, 4.0]),
        point(2, B2b, "push d to e", false, [10.0, 0.0]),
    ];
    let a = groot_core::latent::embed::alignment(&points);
    let (b2b, sep) = (
        Family::ALL.iter().position(|f| *f == B2b).unwrap(),
        Family::ALL.iter().position(|f| *f == Sep).unwrap(),
    );
    assert_eq!(a.confusion[b2b][b2b], 1);
    assert_eq!(
        a.confusion[sep][b2b], 1,
        "the separate video's nearest sentence"
    );
    assert_eq!(a.confusion.iter().flatten().sum::<usize>(), 2);
    assert_eq!(a.own_distance[b2b], 0.0);
    assert_eq!(a.own_distance[sep], 3.0);
    // Video 0's others: 116^0.5 and 10, averaged; video 1's: 101^0.5 and 1.
    assert!((a.other_distance[b2b] - (116f64.sqrt() + 10.0) / 2.0).abs() < 1e-5);
    assert!((a.other_distance[sep] - (101f64.sqrt() + 1.0) / 2.0).abs() < 1e-5);
    let empty = Family::ALL
        .iter()
        .position(|f| *f != B2b && *f != Sep)
        .unwrap();
    assert!(a.own_distance[empty].is_nan());
    // The retrieval summary agrees: one of two videos finds a sentence of its family and its own.
    let r = groot_core::latent::embed::retrieval(&points);
    assert_eq!((r.family_top1, r.own_top1, r.own_top5), (0.5, 0.5, 1.0));
    assert_eq!(r.sentences, 3);
}
