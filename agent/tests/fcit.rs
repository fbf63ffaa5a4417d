//! FCIT ([`ibc_agent::stats::fcit`]): determinism, errors, and p-values on data with
//! known (in)dependence. Parity with the Python package is tested in
//! tests/python/test_fcit.py.

use std::collections::BTreeSet;

use ibc_agent::stats::fcit::{self, Draws, FcitConfig, FcitError, Matrix, MinSamplesSplit};

/// SplitMix64 and Box-Muller: test data without a dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        (-2.0 * self.uniform().ln()).sqrt() * (std::f64::consts::TAU * self.uniform()).cos()
    }
    fn normals(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.normal()).collect()
    }
}

fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

fn p(x: &[f64], y: &[f64], z: Option<&[f64]>, seed: u64) -> f64 {
    let cfg = FcitConfig {
        seed,
        ..FcitConfig::default()
    };
    fcit::test(Matrix::column(x), Matrix::column(y), z.map(Matrix::column), &cfg).unwrap()
}

#[test]
fn same_seed_same_outcome_on_any_thread_count() {
    let mut rng = Rng(1);
    let n = 3000;
    let x = rng.normals(n);
    let z = add(&x, &rng.normals(n));
    let y = add(&z, &rng.normals(n));
    let cfg = FcitConfig {
        seed: 42,
        ..FcitConfig::default()
    };
    for z in [None, Some(Matrix::column(&z))] {
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| fcit::test_detailed(Matrix::column(&x), Matrix::column(&y), z, &cfg).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(5));
        assert_eq!(
            one,
            fcit::test_detailed(Matrix::column(&x), Matrix::column(&y), z, &cfg).unwrap()
        );
        let other = fcit::test_detailed(
            Matrix::column(&x),
            Matrix::column(&y),
            z,
            &FcitConfig {
                seed: 43,
                ..cfg.clone()
            },
        )
        .unwrap();
        assert_ne!(one.mse_full, other.mse_full);
    }
}

#[test]
fn generated_draws_replay_to_the_same_outcome() {
    let mut rng = Rng(2);
    let n = 400;
    let (x, y) = (rng.normals(n), rng.normals(n));
    let cfg = FcitConfig::default();
    let draws = Draws::generate(n, false, &cfg);
    let direct = fcit::test_detailed(Matrix::column(&x), Matrix::column(&y), None, &cfg).unwrap();
    let replayed = fcit::test_with_draws(Matrix::column(&x), Matrix::column(&y), None, &cfg, &draws).unwrap();
    assert_eq!(direct, replayed);
}

#[test]
fn dependent_data_is_rejected_and_independent_data_is_not() {
    let mut rng = Rng(3);
    let n = 2000;
    let x = rng.normals(n);
    let y: Vec<f64> = x.iter().zip(rng.normals(n)).map(|(a, e)| a.sin() + 0.5 * e).collect();
    assert!(p(&x, &y, None, 0) < 1e-4);
    let w = rng.normals(n);
    assert!(p(&x, &w, None, 0) > 0.01);
}

#[test]
fn chain_fork_and_collider() {
    let mut rng = Rng(4);
    let n = 2000;
    // Chain x -> z -> y: dependent, but independent given z.
    let x = rng.normals(n);
    let z = add(&x, &rng.normals(n));
    let y = add(&z, &rng.normals(n));
    assert!(p(&x, &y, None, 1) < 1e-3);
    assert!(p(&x, &y, Some(&z), 1) > 0.01);
    // Fork with a binary common cause.
    let zb: Vec<f64> = (0..n).map(|_| f64::from(u8::from(rng.uniform() < 0.5))).collect();
    let x = add(&zb, &rng.normals(n).iter().map(|e| 0.3 * e).collect::<Vec<_>>());
    let y = add(&zb, &rng.normals(n).iter().map(|e| 0.3 * e).collect::<Vec<_>>());
    assert!(p(&x, &y, None, 2) < 1e-3);
    assert!(p(&x, &y, Some(&zb), 2) > 0.01);
    // Collider x -> z <- y: independent, dependent given z.
    let x = rng.normals(n);
    let y = rng.normals(n);
    let z: Vec<f64> = add(
        &add(&x, &y),
        &rng.normals(n).iter().map(|e| 0.3 * e).collect::<Vec<_>>(),
    );
    assert!(p(&x, &y, None, 3) > 0.01);
    assert!(p(&x, &y, Some(&z), 3) < 1e-3);
}

#[test]
fn false_positive_rate_under_independence_is_near_alpha() {
    let mut rng = Rng(5);
    let n = 300;
    let trials = 200;
    let mut rejected = 0;
    for t in 0..trials {
        let (x, y, z) = (rng.normals(n), rng.normals(n), rng.normals(n));
        let z = (t % 2 == 1).then_some(&z[..]);
        if p(&x, &y, z, t) < 0.05 {
            rejected += 1;
        }
    }
    let rate = f64::from(rejected) / f64::from(trials as u32);
    assert!((0.01..=0.10).contains(&rate), "false-positive rate {rate}");
}

#[test]
fn multi_column_variables_and_the_role_swap() {
    let mut rng = Rng(6);
    let n = 1000;
    let x = rng.normals(n);
    let noise = rng.normals(2 * n);
    // y has 2 columns, both driven by x: the package predicts the
    // 1-column variable, so x and y swap.
    let y: Vec<f64> = (0..2 * n)
        .map(|i| x[i / 2] * (1.0 + (i % 2) as f64) + 0.5 * noise[i])
        .collect();
    let cfg = FcitConfig::default();
    let y2 = Matrix::new(&y, n, 2).unwrap();
    let out = fcit::test_detailed(Matrix::column(&x), y2, None, &cfg).unwrap();
    assert!(out.swapped);
    assert!(out.p_value < 1e-3);
    let back = fcit::test_detailed(y2, Matrix::column(&x), None, &cfg).unwrap();
    assert!(!back.swapped);
    // A discrete x is never the target.
    let disc = FcitConfig {
        discrete: [true, false],
        ..cfg
    };
    assert!(
        fcit::test_detailed(y2, Matrix::column(&x), None, &disc)
            .unwrap()
            .swapped
    );
}

#[test]
fn constant_target_gives_p_one() {
    let mut rng = Rng(7);
    let x = rng.normals(200);
    let y = vec![3.0; 200];
    assert_eq!(p(&x, &y, None, 0), 1.0);
}

#[test]
fn grid_without_cross_validation() {
    let mut rng = Rng(8);
    let n = 500;
    let x = rng.normals(n);
    let y = add(&x, &rng.normals(n));
    for (grid, want) in [
        (vec![], MinSamplesSplit::Count(2)),
        (vec![MinSamplesSplit::Fraction(0.05)], MinSamplesSplit::Fraction(0.05)),
    ] {
        let cfg = FcitConfig {
            cv_grid: grid,
            ..FcitConfig::default()
        };
        let out = fcit::test_detailed(Matrix::column(&x), Matrix::column(&y), None, &cfg).unwrap();
        assert_eq!(out.chosen, want);
        assert!(out.p_value < 1e-3);
    }
}

#[test]
fn config_serde_defaults_and_grid_forms() {
    let cfg: FcitConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(cfg, FcitConfig::default());
    let cfg: FcitConfig = serde_json::from_str(r#"{"cv_grid": [2, 512, 0.01, 1e-1], "seed": 9}"#).unwrap();
    assert_eq!(
        cfg.cv_grid,
        vec![
            MinSamplesSplit::Count(2),
            MinSamplesSplit::Count(512),
            MinSamplesSplit::Fraction(0.01),
            MinSamplesSplit::Fraction(0.1)
        ]
    );
    assert_eq!(cfg.seed, 9);
    let text = serde_json::to_string(&FcitConfig::default()).unwrap();
    assert_eq!(
        serde_json::from_str::<FcitConfig>(&text).unwrap(),
        FcitConfig::default()
    );
    assert!(serde_json::from_str::<FcitConfig>(r#"{"num_perms": 8}"#).is_err());
    assert_eq!(MinSamplesSplit::Fraction(0.01).resolve(1800), 18);
    assert_eq!(MinSamplesSplit::Fraction(0.01).resolve(50), 2);
    assert_eq!(MinSamplesSplit::Count(512).resolve(10), 512);
}

#[test]
fn bad_inputs_are_errors() {
    let v: Vec<f64> = (0..100).map(f64::from).collect();
    let col = Matrix::column(&v);
    let cfg = FcitConfig::default();
    assert!(matches!(Matrix::new(&v, 30, 3), Err(FcitError::Shape { len: 100, .. })));
    let short = Matrix::column(&v[..99]);
    assert!(matches!(
        fcit::test(col, short, None, &cfg),
        Err(FcitError::RowMismatch { name: "y", .. })
    ));
    assert!(matches!(
        fcit::test(col, col, Some(short), &cfg),
        Err(FcitError::RowMismatch { name: "z", .. })
    ));
    let mut nan = v.clone();
    nan[17] = f64::NAN;
    assert!(matches!(
        fcit::test(col, col, Some(Matrix::column(&nan)), &cfg),
        Err(FcitError::NonFinite {
            name: "z",
            row: 17,
            col: 0,
            ..
        })
    ));
    let mut inf = v.clone();
    inf[3] = f64::INFINITY;
    assert!(matches!(
        fcit::test(Matrix::column(&inf), col, None, &cfg),
        Err(FcitError::NonFinite { name: "x", row: 3, .. })
    ));
    let empty = Matrix::new(&[], 100, 0).unwrap();
    assert!(matches!(
        fcit::test(col, empty, None, &cfg),
        Err(FcitError::NoColumns { name: "y" })
    ));
    assert_eq!(cfg.min_samples(), 20);
    assert!(matches!(
        fcit::test(Matrix::column(&v[..19]), Matrix::column(&v[..19]), None, &cfg),
        Err(FcitError::TooFewSamples { n: 19, needed: 20 })
    ));
    assert!(fcit::test(Matrix::column(&v[..20]), Matrix::column(&v[..20]), None, &cfg).is_ok());
    for bad in [
        FcitConfig {
            num_perm: 1,
            ..FcitConfig::default()
        },
        FcitConfig {
            prop_test: 0.0,
            ..FcitConfig::default()
        },
        FcitConfig {
            prop_test: 1.0,
            ..FcitConfig::default()
        },
        FcitConfig {
            cv_grid: vec![MinSamplesSplit::Count(1), MinSamplesSplit::Count(8)],
            ..FcitConfig::default()
        },
        FcitConfig {
            cv_grid: vec![MinSamplesSplit::Fraction(1.5)],
            ..FcitConfig::default()
        },
    ] {
        assert!(
            matches!(fcit::test(col, col, None, &bad), Err(FcitError::Config(_))),
            "{bad:?}"
        );
    }
    // Draws that do not fit.
    let mut draws = Draws::generate(100, false, &cfg);
    draws.data_permutations[0][0] = draws.data_permutations[0][1];
    assert!(matches!(
        fcit::test_with_draws(col, col, None, &cfg, &draws),
        Err(FcitError::Draws(_))
    ));
    let draws = Draws::generate(100, true, &cfg);
    assert!(matches!(
        fcit::test_with_draws(col, col, None, &cfg, &draws),
        Err(FcitError::Draws(_))
    ));
    assert!(fcit::test_with_draws(col, col, Some(col), &cfg, &draws).is_ok());
}

/// Trajectory data: 40 trajectories of 50 rows, each an AR(1) walk
/// (phi 0.98) that never depends on the environment label, which is the
/// trajectory's parity. With row-level splits a tree tells the trajectory,
/// and so the label, from the walk's level (each test row's neighbours are
/// in the training rows), and the test rejects independence that holds;
/// with splits that keep each trajectory whole it holds its level. The
/// conditional case conditions on a column independent of both.
#[test]
fn splits_by_trajectory_hold_the_level_on_autocorrelated_rows() {
    let (trajectories, length, trials) = (40usize, 50usize, 40u64);
    let groups: Vec<u32> = (0..trajectories as u32)
        .flat_map(|t| std::iter::repeat_n(t, length))
        .collect();
    let label: Vec<f64> = groups.iter().map(|&t| f64::from(t % 2)).collect();
    let (mut by_rows, mut by_trajectories) = (0, 0);
    let mut rng = Rng(11);
    for trial in 0..trials {
        let mut x = Vec::with_capacity(groups.len());
        for _ in 0..trajectories {
            let mut v = rng.normal() * 5.0;
            for _ in 0..length {
                v = 0.98 * v + rng.normal();
                x.push(v);
            }
        }
        let noise = rng.normals(x.len());
        let z = (trial % 2 == 1).then(|| Matrix::column(&noise));
        let cfg = FcitConfig {
            seed: trial,
            discrete: [false, true],
            ..FcitConfig::default()
        };
        let rows = fcit::test(Matrix::column(&x), Matrix::column(&label), z, &cfg).unwrap();
        let whole = fcit::test_grouped(Matrix::column(&x), Matrix::column(&label), z, &groups, &cfg).unwrap();
        by_rows += usize::from(rows < 0.05);
        by_trajectories += usize::from(whole < 0.05);
    }
    // Measured: row-level splits reject 33 of the 40 trials at 0.05,
    // trajectory splits 2 (5%). The bounds: at least half, and at most 2.5
    // times alpha's share.
    assert!(by_rows >= 20, "row-level splits rejected {by_rows} of {trials}");
    assert!(
        by_trajectories <= 5,
        "trajectory splits rejected {by_trajectories} of {trials}"
    );
}

#[test]
fn grouped_draws_never_cut_a_group() {
    let groups: Vec<u32> = [7u32, 7, 7, 2, 2, 9, 9, 9, 9, 4].repeat(10);
    let cfg = FcitConfig {
        seed: 3,
        ..FcitConfig::default()
    };
    let draws = Draws::grouped(&groups, true, &cfg).unwrap();
    // Four groups, num_perm 8: leave one group out, each group once.
    assert_eq!(draws.test_sizes.len(), 4);
    let mut tested = Vec::new();
    for (p, &size) in draws.data_permutations.iter().zip(&draws.test_sizes) {
        let mut sorted = p.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..groups.len() as u32).collect::<Vec<_>>());
        let test: BTreeSet<u32> = p[..size].iter().map(|&r| groups[r as usize]).collect();
        let train: BTreeSet<u32> = p[size..].iter().map(|&r| groups[r as usize]).collect();
        assert_eq!(test.len(), 1);
        assert!(test.is_disjoint(&train), "{test:?} {train:?}");
        tested.extend(p[..size].iter().copied());
    }
    tested.sort_unstable();
    assert_eq!(
        tested,
        (0..groups.len() as u32).collect::<Vec<_>>(),
        "every row tested once"
    );
    // More groups than num_perm: num_perm folds.
    let many: Vec<u32> = (0..200).map(|r| r / 10).collect();
    assert_eq!(
        Draws::grouped(&many, true, &cfg).unwrap().test_sizes.len(),
        cfg.num_perm
    );
    for split in &draws.cv_splits {
        let test: BTreeSet<u32> = split.test.iter().map(|&r| groups[r as usize]).collect();
        let train: BTreeSet<u32> = split.train.iter().map(|&r| groups[r as usize]).collect();
        assert!(test.is_disjoint(&train));
        assert!(split.test.len() >= cfg.n_test_cv(groups.len()));
    }
    assert_eq!(draws, Draws::grouped(&groups, true, &cfg).unwrap(), "seeded");
    let err = fcit::test_grouped(
        Matrix::column(&vec![0.0; 100]),
        Matrix::column(&vec![1.0; 100]),
        None,
        &groups[..99],
        &cfg,
    )
    .unwrap_err();
    assert!(matches!(err, FcitError::RowMismatch { name: "groups", .. }), "{err}");
    assert!(matches!(
        Draws::grouped(&[5; 40], true, &cfg),
        Err(FcitError::Config(_))
    ));
}
