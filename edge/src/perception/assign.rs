//! Optimal assignment (the Hungarian method, Kuhn–Munkres, O(n³) with row
//! and column potentials): which detection continues which track.

/// Cost of a pair that must not be matched.
pub const FORBIDDEN: f64 = f64::INFINITY;

/// The assignment of rows to columns minimising the total cost of
/// `cost[r][c]`, for a `rows × cols` matrix of any shape. Returns, for each
/// row, its column or `None`; pairs of cost [`FORBIDDEN`] are never
/// returned (the row stays unmatched instead).
pub fn assign(cost: &[Vec<f64>], cols: usize) -> Vec<Option<usize>> {
    let rows = cost.len();
    if rows == 0 || cols == 0 {
        return vec![None; rows];
    }
    // Square the problem: dummy rows/columns cost `big`, forbidden pairs
    // cost more than any all-dummy alternative, so they are used only when
    // unavoidable — and then dropped.
    let finite_max = cost
        .iter()
        .flatten()
        .copied()
        .filter(|c| c.is_finite())
        .fold(0.0f64, |a, c| a.max(c.abs()));
    let big = (finite_max + 1.0) * 4.0;
    let forbidden = big * (rows.max(cols) as f64 + 1.0);
    let n = rows.max(cols);
    let at = |r: usize, c: usize| -> f64 {
        if r < rows && c < cols {
            let v = cost[r].get(c).copied().unwrap_or(FORBIDDEN);
            if v.is_finite() { v } else { forbidden }
        } else {
            big
        }
    };
    // e-maxx formulation, 1-based with a virtual column 0.
    let inf = f64::INFINITY;
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; n + 1];
    let mut p = vec![0usize; n + 1]; // p[col] = row matched to col
    let mut way = vec![0usize; n + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![inf; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0;
            for j in 1..=n {
                if used[j] {
                    continue;
                }
                let cur = at(i0 - 1, j - 1) - u[i0] - v[j];
                if cur < minv[j] {
                    minv[j] = cur;
                    way[j] = j0;
                }
                if minv[j] < delta {
                    delta = minv[j];
                    j1 = j;
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; rows];
    for (j, &row) in p.iter().enumerate().skip(1) {
        let (r, c) = (row.wrapping_sub(1), j - 1);
        if r < rows && c < cols && cost[r].get(c).is_some_and(|x| x.is_finite()) {
            out[r] = Some(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    fn total(cost: &[Vec<f64>], a: &[Option<usize>]) -> f64 {
        a.iter()
            .enumerate()
            .filter_map(|(r, c)| c.map(|c| cost[r][c]))
            .sum()
    }

    /// Every injective partial assignment that matches min(rows, cols) pairs.
    fn brute(cost: &[Vec<f64>], cols: usize) -> f64 {
        fn go(cost: &[Vec<f64>], r: usize, used: &mut Vec<bool>, need: usize) -> f64 {
            if r == cost.len() {
                return if need == 0 { 0.0 } else { f64::INFINITY };
            }
            let mut best = if cost.len() - r > need {
                go(cost, r + 1, used, need)
            } else {
                f64::INFINITY
            };
            for c in 0..used.len() {
                if !used[c] && need > 0 {
                    used[c] = true;
                    best = best.min(cost[r][c] + go(cost, r + 1, used, need - 1));
                    used[c] = false;
                }
            }
            best
        }
        go(cost, 0, &mut vec![false; cols], cost.len().min(cols))
    }

    proptest! {
        #[test]
        fn optimal_on_small_matrices(
            rows in 1usize..5, cols in 1usize..5,
            vals in prop::collection::vec(0.0f64..10.0, 25),
        ) {
            let cost: Vec<Vec<f64>> = (0..rows).map(|r| (0..cols).map(|c| vals[r * 5 + c]).collect()).collect();
            let a = assign(&cost, cols);
            let matched = a.iter().flatten().count();
            prop_assert_eq!(matched, rows.min(cols));
            let mut seen = std::collections::HashSet::new();
            prop_assert!(a.iter().flatten().all(|c| seen.insert(*c)), "one row per column");
            prop_assert!((total(&cost, &a) - brute(&cost, cols)).abs() < 1e-9);
        }
    }

    #[test]
    fn forbidden_pairs_stay_unmatched() {
        let cost = vec![vec![FORBIDDEN, 1.0], vec![FORBIDDEN, 2.0]];
        assert_eq!(assign(&cost, 2), vec![Some(1), None]);
        let cost = vec![vec![FORBIDDEN]];
        assert_eq!(assign(&cost, 1), vec![None]);
        assert_eq!(assign(&[], 3), Vec::<Option<usize>>::new());
        assert_eq!(assign(&[vec![]], 0), vec![None]);
    }
}
