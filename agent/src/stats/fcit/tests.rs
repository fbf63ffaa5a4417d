//! Tree correctness against brute force, and the cut-tree identity the
//! cross-validation relies on.

use super::rng::SplitMix64;
use super::tree::{Column, Tree};

fn uniform(rng: &mut SplitMix64) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// `n x d` features (rounded to `levels` values when `Some`, to force ties)
/// and `k` targets.
fn data(seed: u64, n: usize, d: usize, k: usize, levels: Option<f64>) -> (Vec<Column>, Vec<f64>) {
    let mut rng = SplitMix64::stream(seed, 99, 0);
    let cols: Vec<Column> = (0..d)
        .map(|_| {
            let v = (0..n)
                .map(|_| {
                    let u = uniform(&mut rng);
                    (match levels {
                        Some(l) => (u * l).floor() / l,
                        None => u,
                    }) as f32
                })
                .collect();
            Column::new(v)
        })
        .collect();
    let y = (0..n * k)
        .map(|i| {
            let row = i / k;
            cols[0].values[row] as f64 * (1.0 + (i % k) as f64) + 0.3 * uniform(&mut rng)
        })
        .collect();
    (cols, y)
}

fn sse(y: &[f64], k: usize, rows: &[usize]) -> f64 {
    let n = rows.len() as f64;
    (0..k)
        .map(|c| {
            let mean = rows.iter().map(|&r| y[r * k + c]).sum::<f64>() / n;
            rows.iter().map(|&r| (y[r * k + c] - mean).powi(2)).sum::<f64>()
        })
        .sum()
}

/// Brute-force best root split: (feature, threshold) minimizing the
/// children's SSE, first feature and lowest threshold winning ties up to
/// rounding.
fn brute_force_split(cols: &[Column], y: &[f64], k: usize) -> Option<(usize, f64)> {
    let n = cols[0].len();
    let mut best: Option<(f64, usize, f64)> = None;
    for (f, col) in cols.iter().enumerate() {
        let mut v: Vec<f32> = col.values.clone();
        v.sort_by(f32::total_cmp);
        for w in v.windows(2) {
            if w[1] <= w[0] + 1e-7 {
                continue;
            }
            let t = f64::from(w[0]) / 2.0 + f64::from(w[1]) / 2.0;
            let left: Vec<usize> = (0..n).filter(|&r| f64::from(col.values[r]) <= t).collect();
            let right: Vec<usize> = (0..n).filter(|&r| f64::from(col.values[r]) > t).collect();
            let s = sse(y, k, &left) + sse(y, k, &right);
            if best.is_none_or(|(b, _, _)| s < b - 1e-9) {
                best = Some((s, f, t));
            }
        }
    }
    best.map(|(_, f, t)| (f, t))
}

fn stump_predictions(cols: &[Column], y: &[f64], k: usize, f: usize, t: f64) -> Vec<f64> {
    let n = cols[0].len();
    let left: Vec<usize> = (0..n).filter(|&r| f64::from(cols[f].values[r]) <= t).collect();
    let right: Vec<usize> = (0..n).filter(|&r| f64::from(cols[f].values[r]) > t).collect();
    let mean = |rows: &[usize], c: usize| rows.iter().map(|&r| y[r * k + c]).sum::<f64>() / rows.len() as f64;
    (0..n)
        .flat_map(|r| {
            let side = if f64::from(cols[f].values[r]) <= t {
                &left
            } else {
                &right
            };
            (0..k).map(move |c| mean(side, c)).collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn stump_matches_brute_force() {
    for seed in 0..40 {
        for (d, k, levels) in [
            (1, 1, None),
            (3, 1, None),
            (2, 1, Some(5.0)),
            (2, 3, None),
            (3, 2, Some(4.0)),
        ] {
            let n = 9 + (seed as usize * 7) % 40;
            let (cols, y) = data(seed, n, d, k, levels);
            let refs: Vec<&Column> = cols.iter().collect();
            let all = vec![true; n];
            // min_samples_split = n: the root splits, its children cannot.
            let tree = Tree::fit(&refs, &y, k, &all, n);
            let rows: Vec<u32> = (0..n as u32).collect();
            let got = tree.predict(&refs, &rows);
            match brute_force_split(&cols, &y, k) {
                None => assert_eq!(tree.node_count(), 1),
                Some((f, t)) => {
                    assert_eq!(tree.node_count(), 3, "seed {seed} d {d} k {k}");
                    let want = stump_predictions(&cols, &y, k, f, t);
                    for (g, w) in got.iter().zip(&want) {
                        assert!((g - w).abs() < 1e-12, "seed {seed} d {d} k {k}: {g} vs {w}");
                    }
                }
            }
        }
    }
}

#[test]
fn fully_grown_tree_fits_distinct_points_exactly() {
    let (cols, y) = data(3, 200, 2, 1, None);
    let refs: Vec<&Column> = cols.iter().collect();
    let tree = Tree::fit(&refs, &y, 1, &[true; 200], 2);
    let rows: Vec<u32> = (0..200).collect();
    assert_eq!(tree.predict(&refs, &rows), y);
    assert_eq!(tree.leaf_count(), 200);
}

#[test]
fn ties_make_leaves_of_equal_rows() {
    // 4 distinct values of one feature: at most 4 leaves, each the mean of
    // its rows.
    let (cols, y) = data(5, 100, 1, 1, Some(4.0));
    let refs: Vec<&Column> = cols.iter().collect();
    let tree = Tree::fit(&refs, &y, 1, &[true; 100], 2);
    assert_eq!(tree.leaf_count(), 4);
    let rows: Vec<u32> = (0..100).collect();
    let pred = tree.predict(&refs, &rows);
    for (r, &got) in pred.iter().enumerate() {
        let same: Vec<usize> = (0..100).filter(|&s| cols[0].values[s] == cols[0].values[r]).collect();
        let mean = same.iter().map(|&s| y[s]).sum::<f64>() / same.len() as f64;
        assert!((got - mean).abs() < 1e-12);
    }
}

#[test]
fn near_equal_values_are_not_split() {
    // 1e-8 apart: scikit-learn's FEATURE_THRESHOLD treats them as equal.
    let col = Column::new(vec![1.0, 1.0 + 1e-8, 1.0 + 2e-8, 1.0 + 3e-8]);
    let y = [0.0, 1.0, 0.0, 1.0];
    let tree = Tree::fit(&[&col], &y, 1, &[true; 4], 2);
    assert_eq!(tree.node_count(), 1);
}

#[test]
fn cut_tree_equals_tree_grown_with_larger_min_samples_split() {
    for seed in 0..10 {
        let n = 300;
        let (cols, y) = data(seed, n, 2, 1, if seed % 2 == 0 { None } else { Some(7.0) });
        let refs: Vec<&Column> = cols.iter().collect();
        let train: Vec<bool> = (0..n).map(|r| r % 5 != 0).collect();
        let full = Tree::fit(&refs, &y, 1, &train, 2);
        let grid = [2usize, 3, 8, 30, 64, 200, 239, 240, 241, 512];
        let mut stops = vec![0; grid.len()];
        for row in (0..n).filter(|r| r % 5 == 0) {
            full.stop_nodes(&refs, row, &grid, &mut stops);
            for (g, &m) in grid.iter().enumerate() {
                let direct = Tree::fit(&refs, &y, 1, &train, m);
                let want = direct.predict(&refs, &[row as u32]);
                // Equal up to summation order: a cut node sums in the build's
                // order, a leaf in row order.
                let got = full.value(stops[g])[0];
                assert!(
                    (got - want[0]).abs() <= 1e-12 * want[0].abs().max(1.0),
                    "seed {seed} mss {m}"
                );
            }
        }
    }
}

#[test]
fn training_mask_equals_fitting_the_subset() {
    let (cols, y) = data(11, 120, 2, 1, None);
    let refs: Vec<&Column> = cols.iter().collect();
    let train: Vec<bool> = (0..120).map(|r| r % 3 != 1).collect();
    let masked = Tree::fit(&refs, &y, 1, &train, 2);
    let keep: Vec<usize> = (0..120).filter(|&r| train[r]).collect();
    let sub_cols: Vec<Column> = cols
        .iter()
        .map(|c| Column::new(keep.iter().map(|&r| c.values[r]).collect()))
        .collect();
    let sub_y: Vec<f64> = keep.iter().map(|&r| y[r]).collect();
    let sub_refs: Vec<&Column> = sub_cols.iter().collect();
    let sub = Tree::fit(&sub_refs, &sub_y, 1, &vec![true; keep.len()], 2);
    for row in 0..120u32 {
        let v: Vec<f32> = cols.iter().map(|c| c.values[row as usize]).collect();
        let probe: Vec<Column> = v.iter().map(|&x| Column::new(vec![x])).collect();
        let probe_refs: Vec<&Column> = probe.iter().collect();
        assert_eq!(masked.predict(&refs, &[row]), sub.predict(&probe_refs, &[0]));
    }
}

#[test]
fn permuted_column_is_sorted() {
    let (cols, _) = data(2, 500, 1, 1, Some(50.0));
    let perm = SplitMix64::stream(4, 4, 4).permutation(500);
    let p = cols[0].permuted(&perm);
    for (r, &q) in perm.iter().enumerate() {
        assert_eq!(p.values[r], cols[0].values[q as usize]);
    }
    let mut rows = p.order.clone();
    rows.sort_unstable();
    assert_eq!(rows, (0..500).collect::<Vec<u32>>());
    assert!(
        p.order
            .windows(2)
            .all(|w| p.values[w[0] as usize] <= p.values[w[1] as usize])
    );
}

#[test]
fn no_feature_is_one_leaf_with_the_training_mean() {
    let y = [1.0, 2.0, 3.0, 10.0];
    let tree = Tree::fit(&[], &y, 1, &[true, true, true, false], 2);
    assert_eq!(tree.node_count(), 1);
    assert_eq!(tree.value(0), &[2.0]);
}
