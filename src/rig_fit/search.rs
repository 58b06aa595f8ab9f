//! Deterministic derivative-free maximisation for [`super`]: one-dimensional
//! scans for the coarse search, then Nelder-Mead with the standard
//! coefficients (reflection 1, expansion 2, contraction 1/2, shrink 1/2).

/// Maximises `f` along coordinate `i` of `x` over `x[i] + k step`,
/// `|k step| <= half_range`, keeping `x[i]` unless a value does better than
/// `fx` (`f(x)`). Returns the best value.
pub fn scan(f: &mut dyn FnMut(&[f64]) -> f64, x: &mut [f64], fx: f64, i: usize, half_range: f64, step: f64) -> f64 {
    let (start, mut best) = (x[i], (fx, x[i]));
    let n = (half_range / step).round() as i64;
    for k in -n..=n {
        if k == 0 {
            continue;
        }
        x[i] = start + k as f64 * step;
        let v = f(x);
        if v > best.0 {
            best = (v, x[i]);
        }
    }
    x[i] = best.1;
    best.0
}

/// Maximises `f` from `x0` with an initial simplex of `step` along each
/// coordinate, for at most `max_evals` evaluations or until the values of
/// the simplex lie within `f_tol` and its extent within `x_tol`. Returns the
/// best point, its value and the evaluations used.
pub fn nelder_mead(
    f: &mut dyn FnMut(&[f64]) -> f64,
    x0: &[f64],
    step: f64,
    max_evals: usize,
    f_tol: f64,
    x_tol: f64,
) -> (Vec<f64>, f64, usize) {
    let n = x0.len();
    let mut evals = 0;
    let mut eval = |x: &[f64], evals: &mut usize| {
        *evals += 1;
        // Minimised internally; a NaN is the worst value.
        let v = f(x);
        if v.is_nan() {
            f64::INFINITY
        } else {
            -v
        }
    };
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(n + 1);
    simplex.push((x0.to_vec(), eval(x0, &mut evals)));
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += step;
        let v = eval(&x, &mut evals);
        simplex.push((x, v));
    }
    while evals < max_evals {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (simplex[0].1, simplex[n].1);
        let extent = simplex[1..].iter().flat_map(|(x, _)| x.iter().zip(&simplex[0].0).map(|(a, b)| (a - b).abs())).fold(0.0, f64::max);
        if (worst - best).abs() <= f_tol && extent <= x_tol {
            break;
        }
        let centroid: Vec<f64> = (0..n).map(|j| simplex[..n].iter().map(|(x, _)| x[j]).sum::<f64>() / n as f64).collect();
        let along = |t: f64| -> Vec<f64> { centroid.iter().zip(&simplex[n].0).map(|(c, w)| c + t * (c - w)).collect() };
        let xr = along(1.0);
        let fr = eval(&xr, &mut evals);
        if fr < simplex[0].1 {
            let xe = along(2.0);
            let fe = eval(&xe, &mut evals);
            simplex[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[n - 1].1 {
            simplex[n] = (xr, fr);
        } else {
            let (xc, fc) = if fr < simplex[n].1 {
                let xc = along(0.5);
                let fc = eval(&xc, &mut evals);
                (xc, fc)
            } else {
                let xc = along(-0.5);
                let fc = eval(&xc, &mut evals);
                (xc, fc)
            };
            if fc < simplex[n].1.min(fr) {
                simplex[n] = (xc, fc);
            } else {
                let b = simplex[0].0.clone();
                for (x, v) in simplex.iter_mut().skip(1) {
                    x.iter_mut().zip(&b).for_each(|(xi, bi)| *xi = bi + 0.5 * (*xi - bi));
                    *v = eval(x, &mut evals);
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (x, v) = simplex.swap_remove(0);
    (x, -v, evals)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nelder_mead_finds_the_peak_of_a_tilted_bowl() {
        let peak = [0.7, -1.3, 2.1];
        let mut f = |x: &[f64]| -> f64 {
            -(x[0] - peak[0]).powi(2)
                - 3.0 * (x[1] - peak[1]).powi(2)
                - 0.5 * (x[2] - peak[2]).powi(2)
                - 0.4 * (x[0] - peak[0]) * (x[1] - peak[1])
        };
        let (x, v, evals) = nelder_mead(&mut f, &[0.0; 3], 1.0, 2000, 1e-14, 1e-7);
        assert!(evals < 2000);
        assert!(v > -1e-10, "{v}");
        for (a, b) in x.iter().zip(peak) {
            assert!((a - b).abs() < 1e-4, "{x:?}");
        }
    }

    #[test]
    fn scan_keeps_the_start_unless_a_step_is_better() {
        let mut f = |x: &[f64]| -(x[0] - 2.0).abs();
        let mut x = [0.0];
        let fx = f(&x);
        let v = scan(&mut f, &mut x, fx, 0, 3.0, 1.0);
        assert_eq!((x[0], v), (2.0, 0.0));
        let mut flat = |_: &[f64]| 1.0;
        let mut y = [0.5];
        assert_eq!(scan(&mut flat, &mut y, 1.0, 0, 3.0, 1.0), 1.0);
        assert_eq!(y[0], 0.5);
    }
}
