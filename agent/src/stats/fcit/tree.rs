//! CART regression trees with scikit-learn's `DecisionTreeRegressor`
//! semantics as FCIT uses them: squared-error criterion, best splits over
//! every feature, `min_samples_leaf = 1`, no depth limit, features compared
//! as `f32` (scikit-learn casts `X` to `float32`) against `f64` thresholds.
//!
//! Mirrored details of scikit-learn's `BestSplitter` and depth-first
//! builder:
//! - a node is a leaf when it has fewer than `min_samples_split` samples, when
//!   its impurity (mean over outputs of the variance) is `<= f64::EPSILON`, or
//!   when no feature can split it;
//! - two sorted neighbours `a <= b` can be split between only when
//!   `b > a + 1e-7` in `f32` arithmetic (`FEATURE_THRESHOLD`), and a feature
//!   whose range is within `1e-7` is constant in the node;
//! - the split maximizes `sum_left^2 / n_left + sum_right^2 / n_right` (summed
//!   over outputs), the first maximum winning; the threshold is
//!   `a / 2 + b / 2` in `f64`, or `a` when that rounds to `b`;
//! - samples with `x <= threshold` go left, at fit and at prediction time.
//!
//! scikit-learn visits features in a random order, which only decides exact
//! ties between features; here the lower feature index wins.
//!
//! The builder presorts: each feature's samples are sorted once per FCIT run
//! ([`Column`]), each fit filters that order down to its training rows in
//! O(n), and splitting a node stable-partitions every other feature's slice,
//! so a fit costs O(n * features * depth) with no sorting.
//!
//! Because the split chosen at a node never depends on `min_samples_split`,
//! the tree grown with a larger `min_samples_split` is the tree grown with 2
//! cut at its first node with fewer samples: [`Tree::stop_nodes`] reads the
//! predictions of a whole grid of `min_samples_split` values off one tree.

/// scikit-learn's `FEATURE_THRESHOLD` (`_splitter.pyx`).
pub(crate) const FEATURE_THRESHOLD: f32 = 1e-7;

/// scikit-learn's `EPSILON` for the impurity of a pure node (`_tree.pyx`).
const IMPURITY_EPSILON: f64 = f64::EPSILON;

/// Marks a leaf in [`Node::feature`].
const LEAF: u32 = u32::MAX;

/// One feature over all `n` rows of a test, with the rows sorted by value.
#[derive(Clone, Debug)]
pub(crate) struct Column {
    /// The value of each row.
    pub(crate) values: Vec<f32>,
    /// Every row index, ascending by value (ties by row index).
    pub(crate) order: Vec<u32>,
}

impl Column {
    /// A column and its sort order. Values must not be NaN.
    pub(crate) fn new(values: Vec<f32>) -> Self {
        let mut order: Vec<u32> = (0..values.len() as u32).collect();
        order.sort_by(|&a, &b| values[a as usize].total_cmp(&values[b as usize]));
        Self { values, order }
    }

    /// The column whose row `r` is this column's row `perm[r]`, sorted in
    /// O(n) from this column's order. `perm` must be a permutation of the
    /// rows.
    pub(crate) fn permuted(&self, perm: &[u32]) -> Self {
        let values = perm.iter().map(|&p| self.values[p as usize]).collect();
        let mut inverse = vec![0u32; perm.len()];
        for (r, &p) in perm.iter().enumerate() {
            inverse[p as usize] = r as u32;
        }
        let order = self.order.iter().map(|&s| inverse[s as usize]).collect();
        Self { values, order }
    }

    /// The number of rows.
    pub(crate) fn len(&self) -> usize {
        self.values.len()
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    /// Split feature, or [`LEAF`].
    feature: u32,
    threshold: f64,
    left: u32,
    right: u32,
    n_samples: u32,
}

/// A fitted regression tree. Every node, internal ones included, keeps its
/// mean target and sample count, so the tree can be cut at any
/// `min_samples_split` after the fact.
#[derive(Clone, Debug)]
pub(crate) struct Tree {
    nodes: Vec<Node>,
    /// Node `i`'s mean target, outputs `i*k .. (i+1)*k`.
    values: Vec<f64>,
    k: usize,
}

#[derive(Clone, Copy, Debug)]
struct Entry {
    x: f32,
    row: u32,
    /// The row's first target, kept here so the scans read memory in order.
    y: f64,
}

struct Split {
    feature: usize,
    /// Samples going left.
    n_left: usize,
    threshold: f64,
}

struct Pending {
    start: usize,
    end: usize,
    /// Parent node and whether this is its left child.
    parent: Option<(usize, bool)>,
}

struct Builder<'a> {
    /// Targets, row-major with `k` outputs.
    y: &'a [f64],
    k: usize,
    /// Per feature, the node's samples in `start..end`, sorted by value.
    sorted: Vec<Vec<Entry>>,
    scratch: Vec<Entry>,
    goes_left: Vec<bool>,
    sum: Vec<f64>,
    sum_left: Vec<f64>,
    /// `inverse[i] = 1 / i`.
    inverse: Vec<f64>,
}

impl Builder<'_> {
    /// Best split of `start..end` (node total per output in `self.sum`).
    fn best_split(&mut self, start: usize, end: usize) -> Option<Split> {
        let n = (end - start) as f64;
        let mut best_proxy = f64::NEG_INFINITY;
        let mut best = None;
        for (feature, col) in self.sorted.iter().enumerate() {
            let e = &col[start..end];
            let last = e.len() - 1;
            if e[last].x <= e[0].x + FEATURE_THRESHOLD {
                continue;
            }
            if self.k == 1 {
                let len = e.len();
                let mut screen = best_proxy;
                let total = self.sum[0];
                let mut sl = 0.0;
                for i in 0..last {
                    sl += e[i].y;
                    if e[i + 1].x <= e[i].x + FEATURE_THRESHOLD {
                        continue;
                    }
                    // Reciprocals screen the candidates; the ones that may
                    // win are compared with scikit-learn's own divisions.
                    let sr = total - sl;
                    let approx = sl * sl * self.inverse[i + 1] + sr * sr * self.inverse[len - i - 1];
                    if approx < screen {
                        continue;
                    }
                    let nl = (i + 1) as f64;
                    let proxy = sl * sl / nl + sr * sr / (n - nl);
                    if proxy > best_proxy {
                        best_proxy = proxy;
                        screen = proxy - proxy.abs() * 1e-12;
                        best = Some((feature, i + 1));
                    }
                }
            } else {
                let k = self.k;
                self.sum_left.iter_mut().for_each(|s| *s = 0.0);
                for i in 0..last {
                    let row = e[i].row as usize;
                    for (s, &v) in self.sum_left.iter_mut().zip(&self.y[row * k..(row + 1) * k]) {
                        *s += v;
                    }
                    if e[i + 1].x <= e[i].x + FEATURE_THRESHOLD {
                        continue;
                    }
                    let nl = (i + 1) as f64;
                    let (mut pl, mut pr) = (0.0, 0.0);
                    for (&sl, &total) in self.sum_left.iter().zip(&self.sum) {
                        pl += sl * sl;
                        pr += (total - sl) * (total - sl);
                    }
                    let proxy = pl / nl + pr / (n - nl);
                    if proxy > best_proxy {
                        best_proxy = proxy;
                        best = Some((feature, i + 1));
                    }
                }
            }
        }
        best.map(|(feature, n_left)| {
            let e = &self.sorted[feature][start..end];
            let (a, b) = (f64::from(e[n_left - 1].x), f64::from(e[n_left].x));
            let mut threshold = a / 2.0 + b / 2.0;
            if threshold == b || threshold.is_infinite() {
                threshold = a;
            }
            Split {
                feature,
                n_left,
                threshold,
            }
        })
    }

    /// Reorders every feature's `start..end` so the left child's samples
    /// come first, each side still sorted.
    fn partition(&mut self, start: usize, end: usize, split: &Split) {
        let mid = start + split.n_left;
        for e in &self.sorted[split.feature][start..mid] {
            self.goes_left[e.row as usize] = true;
        }
        for (feature, col) in self.sorted.iter_mut().enumerate() {
            if feature == split.feature {
                continue;
            }
            self.scratch.clear();
            let mut w = start;
            for i in start..end {
                let e = col[i];
                if self.goes_left[e.row as usize] {
                    col[w] = e;
                    w += 1;
                } else {
                    self.scratch.push(e);
                }
            }
            col[w..end].copy_from_slice(&self.scratch);
        }
        for e in &self.sorted[split.feature][start..mid] {
            self.goes_left[e.row as usize] = false;
        }
    }
}

/// Every column's training rows in the column's order, each with its
/// value and its first output.
fn sorted_entries(columns: &[&Column], y: &[f64], k: usize, in_train: &[bool]) -> Vec<Vec<Entry>> {
    columns
        .iter()
        .map(|col| {
            col.order
                .iter()
                .filter(|&&row| in_train[row as usize])
                .map(|&row| Entry {
                    x: col.values[row as usize],
                    row,
                    y: y[row as usize * k],
                })
                .collect()
        })
        .collect()
}

impl Builder<'_> {
    /// The node of sorted rows `start..end`: appends its mean outputs to
    /// `values` and returns its impurity (the mean over outputs of the
    /// variance). `sq` is scratch of `k` sums of squares.
    fn node_values(&mut self, start: usize, end: usize, sq: &mut [f64], values: &mut Vec<f64>) -> f64 {
        let (y, k) = (self.y, self.k);
        self.sum.iter_mut().for_each(|s| *s = 0.0);
        sq.iter_mut().for_each(|s| *s = 0.0);
        let node = &self.sorted[0][start..end];
        if k == 1 {
            let (s, q) = node.iter().fold((0.0, 0.0), |(s, q), e| (s + e.y, q + e.y * e.y));
            self.sum[0] = s;
            sq[0] = q;
        } else {
            for e in node {
                let row = e.row as usize;
                for c in 0..k {
                    let v = y[row * k + c];
                    self.sum[c] += v;
                    sq[c] += v * v;
                }
            }
        }
        let n = (end - start) as f64;
        let mut impurity = 0.0;
        for (&s, &q) in self.sum.iter().zip(sq.iter()) {
            let mean = s / n;
            values.push(mean);
            impurity += q / n - mean * mean;
        }
        impurity / k as f64
    }
}

impl Tree {
    /// Fits a tree on the rows with `in_train[row]` (all `columns` have
    /// `in_train.len()` rows; `y` is row-major with `k >= 1` outputs), with
    /// scikit-learn's `min_samples_split` as an absolute count (>= 2).
    /// `columns` may be empty (the tree is then one leaf).
    pub(crate) fn fit(columns: &[&Column], y: &[f64], k: usize, in_train: &[bool], min_samples_split: usize) -> Self {
        let n_rows = in_train.len();
        debug_assert!(columns.iter().all(|c| c.len() == n_rows));
        debug_assert_eq!(y.len(), n_rows * k);
        let sorted = sorted_entries(columns, y, k, in_train);
        if columns.is_empty() {
            return Self::constant(y, k, in_train);
        }
        let n_train = sorted[0].len();
        let mut builder = Builder {
            y,
            k,
            sorted,
            scratch: Vec::with_capacity(n_train),
            goes_left: vec![false; n_rows],
            sum: vec![0.0; k],
            sum_left: vec![0.0; k],
            inverse: (0..=n_train).map(|i| 1.0 / i as f64).collect(),
        };
        let mut tree = Self {
            nodes: Vec::with_capacity(2 * n_train / min_samples_split.max(2) + 1),
            values: Vec::new(),
            k,
        };
        let mut sq = vec![0.0; k];
        let mut leaves = Vec::new();
        let mut stack = vec![Pending {
            start: 0,
            end: n_train,
            parent: None,
        }];
        while let Some(Pending { start, end, parent }) = stack.pop() {
            let id = tree.nodes.len();
            if let Some((p, is_left)) = parent {
                if is_left {
                    tree.nodes[p].left = id as u32;
                } else {
                    tree.nodes[p].right = id as u32;
                }
            }
            let impurity = builder.node_values(start, end, &mut sq, &mut tree.values);
            let mut node = Node {
                feature: LEAF,
                threshold: 0.0,
                left: LEAF,
                right: LEAF,
                n_samples: (end - start) as u32,
            };
            if end - start >= min_samples_split
                && impurity > IMPURITY_EPSILON
                && let Some(split) = builder.best_split(start, end)
            {
                builder.partition(start, end, &split);
                node.feature = split.feature as u32;
                node.threshold = split.threshold;
                let mid = start + split.n_left;
                stack.push(Pending {
                    start: mid,
                    end,
                    parent: Some((id, false)),
                });
                stack.push(Pending {
                    start,
                    end: mid,
                    parent: Some((id, true)),
                });
            }
            if node.feature == LEAF {
                leaves.push((start, end, id));
            }
            tree.nodes.push(node);
        }
        tree.canonical_leaf_values(&builder.sorted[0], &leaves, y, in_train);
        tree
    }

    /// Recomputes every leaf's mean summing its rows in row order, so that
    /// two trees with the same leaves predict bit-identically whatever
    /// features they split on (the summation order in the build follows the
    /// first feature's sort).
    fn canonical_leaf_values(
        &mut self,
        sorted: &[Entry],
        leaves: &[(usize, usize, usize)],
        y: &[f64],
        in_train: &[bool],
    ) {
        let k = self.k;
        let mut leaf_of = vec![0u32; in_train.len()];
        for &(start, end, id) in leaves {
            for e in &sorted[start..end] {
                leaf_of[e.row as usize] = id as u32;
            }
            self.values[id * k..(id + 1) * k].iter_mut().for_each(|v| *v = 0.0);
        }
        for (row, _) in in_train.iter().enumerate().filter(|(_, t)| **t) {
            let id = leaf_of[row] as usize;
            for c in 0..k {
                self.values[id * k + c] += y[row * k + c];
            }
        }
        for &(start, end, id) in leaves {
            let n = (end - start) as f64;
            self.values[id * k..(id + 1) * k].iter_mut().for_each(|v| *v /= n);
        }
    }

    /// One leaf predicting the training mean (a fit with no feature).
    fn constant(y: &[f64], k: usize, in_train: &[bool]) -> Self {
        let mut values = vec![0.0; k];
        let mut n = 0usize;
        for (row, _) in in_train.iter().enumerate().filter(|(_, t)| **t) {
            n += 1;
            for (v, &t) in values.iter_mut().zip(&y[row * k..(row + 1) * k]) {
                *v += t;
            }
        }
        values.iter_mut().for_each(|v| *v /= n.max(1) as f64);
        Self {
            nodes: vec![Node {
                feature: LEAF,
                threshold: 0.0,
                left: LEAF,
                right: LEAF,
                n_samples: n as u32,
            }],
            values,
            k,
        }
    }

    /// The leaf that row `row` of `columns` (the fit's columns, in order)
    /// falls into.
    pub(crate) fn leaf(&self, columns: &[&Column], row: usize) -> usize {
        let mut id = 0;
        loop {
            let node = &self.nodes[id];
            if node.feature == LEAF {
                return id;
            }
            let x = f64::from(columns[node.feature as usize].values[row]);
            id = if x <= node.threshold { node.left } else { node.right } as usize;
        }
    }

    /// For each `min_samples_split[g]`, the node where the tree grown with
    /// that value would predict row `row`: the first node on the row's path
    /// with fewer samples, else the leaf. Written to `out[g]`.
    pub(crate) fn stop_nodes(&self, columns: &[&Column], row: usize, min_samples_split: &[usize], out: &mut [usize]) {
        let mut pending = out.len();
        out.iter_mut().for_each(|o| *o = usize::MAX);
        let mut id = 0;
        loop {
            let node = &self.nodes[id];
            for (o, &m) in out.iter_mut().zip(min_samples_split) {
                if *o == usize::MAX && (node.n_samples as usize) < m {
                    *o = id;
                    pending -= 1;
                }
            }
            if node.feature == LEAF || pending == 0 {
                for o in out.iter_mut().filter(|o| **o == usize::MAX) {
                    *o = id;
                }
                return;
            }
            let x = f64::from(columns[node.feature as usize].values[row]);
            id = if x <= node.threshold { node.left } else { node.right } as usize;
        }
    }

    /// Node `id`'s mean target (`k` outputs).
    pub(crate) fn value(&self, id: usize) -> &[f64] {
        &self.values[id * self.k..(id + 1) * self.k]
    }

    /// The number of nodes.
    #[cfg(test)]
    pub(crate) fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The number of leaves.
    #[cfg(test)]
    pub(crate) fn leaf_count(&self) -> usize {
        self.nodes.iter().filter(|n| n.feature == LEAF).count()
    }

    /// Predictions for `rows`, row-major with `k` outputs each.
    pub(crate) fn predict(&self, columns: &[&Column], rows: &[u32]) -> Vec<f64> {
        let mut out = Vec::with_capacity(rows.len() * self.k);
        for &row in rows {
            out.extend_from_slice(self.value(self.leaf(columns, row as usize)));
        }
        out
    }
}
