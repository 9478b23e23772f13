use crate::bench::{preset, run, BenchConfig, Method};
use crate::dataset::{Episode, Split};
use crate::glyphs::{generate, generate_at, GlyphSpec};
use crate::methods::{online_rounds, pixel_nn, Matching, TrainConfig};
use crate::net::ConvNet;
use crate::omniglot;
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::collections::HashSet;

fn small() -> GlyphSpec {
    GlyphSpec {
        background_alphabets: 3,
        background_characters: 20,
        evaluation_alphabets: 2,
        evaluation_characters: 10,
        renderings: 8,
        ..GlyphSpec::default()
    }
}

#[test]
fn glyphs_have_the_specified_sizes_and_are_reproducible() {
    let spec = small();
    let a = generate(&spec);
    assert_eq!((a.background.len(), a.evaluation.len()), (20, 10));
    let alphabets: HashSet<_> = a.background.classes.iter().map(|c| &c.alphabet).collect();
    assert_eq!(alphabets.len(), 3);
    assert!((0..20).all(|c| a.background.count(c) == 8));
    let b = generate(&spec);
    assert_eq!(a.evaluation.image(3, 5), b.evaluation.image(3, 5));
    let other = generate(&GlyphSpec { seed: 1, ..spec });
    assert_ne!(a.evaluation.image(3, 5), other.evaluation.image(3, 5));
    // Renderings of one character differ; every image has ink and blank paper.
    assert_ne!(a.background.image(0, 0), a.background.image(0, 1));
    for c in 0..20 {
        let image = a.background.image(c, 0);
        let ink = image.iter().filter(|&&p| p > 127).count();
        assert!(ink > 10 && ink < 400, "class {c}: {ink} inked pixels of 784");
    }
}

#[test]
fn rotations_add_three_classes_each_and_four_quarters_are_the_identity() {
    let d = generate(&small()).background;
    let r = d.with_rotations();
    assert_eq!(r.len(), 4 * d.len());
    assert_eq!(r.image(4, 2), d.image(1, 2));
    let s = d.size;
    // A quarter turn moves the pixel at (y, x) to (x, s − 1 − y).
    let (a, q) = (r.image(0, 0), r.image(1, 0));
    for (y, x) in [(3, 5), (10, 20), (27, 0)] {
        assert_eq!(q[x * s + (s - 1 - y)], a[y * s + x]);
    }
    let mut again = Split::new(s);
    again.push(r.classes[3].clone(), vec![r.image(3, 0).to_vec()]);
    assert_eq!(
        again.with_rotations().image(1, 0),
        d.image(0, 0),
        "270° and 90° more is 360°"
    );
}

#[test]
fn episodes_draw_distinct_classes_and_images_with_their_labels() {
    let d = generate(&small()).evaluation;
    let e = Episode::sample(&d, 5, 2, 3, &mut StdRng::seed_from_u64(4));
    assert_eq!((e.support.len(), e.query.len()), (10, 15));
    let all: HashSet<_> = e.support.iter().chain(&e.query).collect();
    assert_eq!(all.len(), 25, "an image drawn twice");
    let classes: HashSet<_> = e.support.iter().map(|(c, _)| c).collect();
    assert_eq!(classes.len(), 5);
    for (items, labels) in [(&e.support, &e.support_labels), (&e.query, &e.query_labels)] {
        for ((c, _), l) in items.iter().zip(labels) {
            let same: Vec<_> = e
                .support
                .iter()
                .zip(&e.support_labels)
                .filter(|((sc, _), _)| sc == c)
                .collect();
            assert!(same.iter().all(|(_, sl)| *sl == l), "one class, two labels");
        }
    }
    let rounds = online_rounds(&d, 5, 4, &mut StdRng::seed_from_u64(4));
    assert_eq!(rounds.len(), 4);
    for round in &rounds {
        let labels: HashSet<_> = round.iter().map(|(_, l)| *l).collect();
        assert_eq!(labels.len(), 5, "each class once per round");
    }
}

#[test]
fn pixel_nn_answers_a_query_that_is_its_support_image() {
    let d = generate(&small()).evaluation;
    let mut e = Episode::sample(&d, 5, 1, 1, &mut StdRng::seed_from_u64(2));
    assert!(pixel_nn(&d, &e) >= 0.2);
    e.query = e.support.clone();
    e.query_labels = e.support_labels.clone();
    assert_eq!(pixel_nn(&d, &e), 1.0);
}

#[test]
fn omniglot_layout_round_trips_through_png_and_names_what_is_missing() {
    let spec = GlyphSpec {
        background_alphabets: 2,
        background_characters: 3,
        evaluation_alphabets: 1,
        evaluation_characters: 2,
        renderings: 3,
        ..GlyphSpec::default()
    };
    let dir = std::env::temp_dir().join(format!("limber-omniglot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    omniglot::write(&generate_at(&spec, 105), &dir).unwrap();
    assert!(dir
        .join("images_background/Alphabet_01/character01/0001_01.png")
        .is_file());
    let loaded = omniglot::load(&dir, 28).unwrap();
    let direct = generate(&spec);
    assert_eq!(loaded.background.len(), 3);
    assert_eq!(loaded.evaluation.classes, direct.evaluation.classes);
    // The 105 × 105 rendering area-averaged to 28 × 28 is the 28 × 28 rendering up to
    // anti-aliasing.
    for (split, want) in [
        (&loaded.background, &direct.background),
        (&loaded.evaluation, &direct.evaluation),
    ] {
        for c in 0..split.len() {
            let (a, b) = (split.image(c, 1), want.image(c, 1));
            let diff = a
                .iter()
                .zip(b)
                .map(|(&x, &y)| (f64::from(x) - f64::from(y)).abs())
                .sum::<f64>();
            let ink = b.iter().map(|&y| f64::from(y)).sum::<f64>();
            assert!(
                diff < 0.5 * ink,
                "class {c}: |loaded − generated| {diff} against ink {ink}"
            );
        }
    }
    std::fs::remove_dir_all(dir.join("images_evaluation")).unwrap();
    let err = omniglot::load(&dir, 28).unwrap_err().to_string();
    assert!(
        err.contains("images_evaluation") && err.contains("no such folder"),
        "{err}"
    );
    let png = dir.join("images_background/Alphabet_01/character01/0001_01.png");
    std::fs::write(&png, b"not a png").unwrap();
    let err = omniglot::load(&dir, 28).unwrap_err().to_string();
    assert!(
        err.contains("0001_01.png") && err.contains("not a readable PNG"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn tiny_net() -> ConvNet {
    ConvNet {
        size: 28,
        channels: 8,
        blocks: 4,
    }
}

fn tiny_train(steps: usize) -> TrainConfig {
    TrainConfig {
        steps,
        queries: 3,
        ..preset("quick").unwrap().train
    }
}

#[test]
fn matching_training_lowers_its_loss_on_held_out_background_episodes() {
    // Trained on half the background classes, scored on the other half (still background).
    let d = generate(&GlyphSpec {
        background_alphabets: 4,
        background_characters: 60,
        ..small()
    })
    .background;
    let (mut train, mut held) = (Split::new(28), Split::new(28));
    for c in 0..d.len() {
        let images = (0..d.count(c)).map(|i| d.image(c, i).to_vec()).collect();
        if c % 2 == 0 { &mut train } else { &mut held }.push(d.classes[c].clone(), images);
    }
    let mean = |m: &Matching| {
        let mut rng = StdRng::seed_from_u64(99);
        (0..100)
            .map(|_| m.score(&held, &Episode::sample(&held, 5, 1, 3, &mut rng)))
            .sum::<f64>()
            / 100.0
    };
    let mut rng = StdRng::seed_from_u64(0);
    let mut m = Matching::new(tiny_net(), 0, &mut rng);
    let before = mean(&m);
    m.train(&train, 5, &tiny_train(150), &mut rng);
    let after = mean(&m);
    assert!(
        after > before + 0.05,
        "held-out 5-way 1-shot accuracy {before} → {after}"
    );
}

#[test]
fn the_benchmark_scores_every_method_on_every_ways_and_shots() {
    let cfg = BenchConfig {
        glyphs: small(),
        net: tiny_net(),
        train: TrainConfig {
            rounds: 3,
            slots: 32,
            key_size: 16,
            fce_steps: 1,
            ..tiny_train(3)
        },
        eval: crate::bench::EvalConfig {
            episodes: 4,
            queries: 2,
            ways: vec![5],
            shots: vec![1, 2],
            seed: 7,
        },
        ..preset("quick").unwrap()
    };
    let data = generate(&cfg.glyphs);
    let rows = run(&cfg, &data, &|_| {});
    let names: Vec<_> = rows.iter().map(|r| (r.method.as_str(), r.shots)).collect();
    let want: Vec<_> = [Method::PixelNn, Method::Matching, Method::Lrre, Method::Maml]
        .iter()
        .flat_map(|m| [(m.name(), 1), (m.name(), 2)])
        .collect();
    assert_eq!(names, want);
    for r in &rows {
        assert!((0.0..=1.0).contains(&r.accuracy) && r.episodes == 4, "{r:?}");
        assert!(r.interval[0] <= r.accuracy && r.accuracy <= r.interval[1]);
    }
    assert_eq!(run(&cfg, &data, &|_| {}), rows, "a seeded run repeats");
}
