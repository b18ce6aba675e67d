//! `dm_control.utils.rewards.tolerance` (dm_control 1.0.50) with its sigmoids, in f64: 1 when `x`
//! lies within `[lower, upper]`, falling off outside with the distance to the nearer bound, scaled
//! by `margin`, through a sigmoid that is `value_at_margin` at distance `margin`.
//!
//! The operations are numpy's, in its order. One detail depends on how the Python code calls it:
//! numpy computes `y ** 2` with libm `pow` on a scalar (`x` a Python or numpy float) but as
//! `y * y` on an array, and the two differ in the last bit now and then. [`Tolerance::scalar`]
//! is the first, [`Tolerance::element`] one element of the second; the suite's tasks call one or
//! the other for each term. The sigmoids' scales use the C library's `acosh` and `atanh`, as
//! numpy does. Against the recorded table (`tolerance.npz`) every value is bit-exact except the
//! `tanh_squared` ones, which differ by up to 3e-16: numpy evaluates `tanh` with a SIMD
//! polynomial of its own, not the C library's (no suite task of this crate uses that sigmoid).

use crate::env::np_square_pow;

// numpy's `arccosh` and `arctanh` call the C library's `acosh` and `atanh`; Rust's `f64::acosh`
// and `f64::atanh` are formulas of its own, which differ from them in the last bit now and then.
unsafe extern "C" {
    /// The C library's `acosh`.
    safe fn acosh(x: f64) -> f64;
    /// The C library's `atanh`.
    safe fn atanh(x: f64) -> f64;
}

/// The sigmoid of a [`Tolerance`] (dm_control's `sigmoid` names in brackets).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sigmoid {
    /// `exp(-0.5 (x s)²)` (`gaussian`, dm_control's default).
    Gaussian,
    /// `1 / cosh(x s)` (`hyperbolic`).
    Hyperbolic,
    /// `1 / ((x s)² + 1)` (`long_tail`).
    LongTail,
    /// `1 / (|x| s + 1)` (`reciprocal`).
    Reciprocal,
    /// `(1 + cos(π x s)) / 2` for `|x s| < 1`, else 0 (`cosine`).
    Cosine,
    /// `1 - x s` for `|x s| < 1`, else 0 (`linear`).
    Linear,
    /// `1 - (x s)²` for `|x s| < 1`, else 0 (`quadratic`).
    Quadratic,
    /// `1 - tanh(x s)²` (`tanh_squared`).
    TanhSquared,
}

impl Sigmoid {
    /// Every sigmoid, in dm_control's order.
    pub const ALL: [Sigmoid; 8] = [
        Sigmoid::Gaussian,
        Sigmoid::Hyperbolic,
        Sigmoid::LongTail,
        Sigmoid::Reciprocal,
        Sigmoid::Cosine,
        Sigmoid::Linear,
        Sigmoid::Quadratic,
        Sigmoid::TanhSquared,
    ];

    /// dm_control's name of the sigmoid.
    pub fn name(self) -> &'static str {
        match self {
            Sigmoid::Gaussian => "gaussian",
            Sigmoid::Hyperbolic => "hyperbolic",
            Sigmoid::LongTail => "long_tail",
            Sigmoid::Reciprocal => "reciprocal",
            Sigmoid::Cosine => "cosine",
            Sigmoid::Linear => "linear",
            Sigmoid::Quadratic => "quadratic",
            Sigmoid::TanhSquared => "tanh_squared",
        }
    }

    /// Whether `value_at_1` may be 0 (dm_control allows it for these three only).
    fn allows_zero(self) -> bool {
        matches!(self, Sigmoid::Cosine | Sigmoid::Linear | Sigmoid::Quadratic)
    }

    /// dm_control's `_sigmoids(x, value_at_1, sigmoid)` for one value; `sq` is numpy's `y ** 2`
    /// of the calling path (see the module docs).
    #[inline]
    fn eval(self, x: f64, value_at_1: f64, sq: fn(f64) -> f64) -> f64 {
        use std::f64::consts::PI;
        let v = value_at_1;
        match self {
            Sigmoid::Gaussian => {
                let scale = (-2.0 * v.ln()).sqrt();
                (-0.5 * sq(x * scale)).exp()
            }
            Sigmoid::Hyperbolic => {
                let scale = acosh(1.0 / v);
                1.0 / (x * scale).cosh()
            }
            Sigmoid::LongTail => {
                let scale = (1.0 / v - 1.0).sqrt();
                1.0 / (sq(x * scale) + 1.0)
            }
            Sigmoid::Reciprocal => {
                let scale = 1.0 / v - 1.0;
                1.0 / (x.abs() * scale + 1.0)
            }
            Sigmoid::Cosine => {
                let scale = (2.0 * v - 1.0).acos() / PI;
                let scaled = x * scale;
                if scaled.abs() < 1.0 {
                    (1.0 + (PI * scaled).cos()) / 2.0
                } else {
                    0.0
                }
            }
            Sigmoid::Linear => {
                let scaled = x * (1.0 - v);
                if scaled.abs() < 1.0 {
                    1.0 - scaled
                } else {
                    0.0
                }
            }
            Sigmoid::Quadratic => {
                let scaled = x * (1.0 - v).sqrt();
                if scaled.abs() < 1.0 {
                    1.0 - sq(scaled)
                } else {
                    0.0
                }
            }
            Sigmoid::TanhSquared => {
                let scale = atanh((1.0 - v).sqrt());
                1.0 - sq((x * scale).tanh())
            }
        }
    }
}

/// The parameters of one `tolerance(x, bounds, margin, sigmoid, value_at_margin)` call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Lower bound of the target interval (inclusive; may be −∞).
    pub lower: f64,
    /// Upper bound of the target interval (inclusive; may be +∞).
    pub upper: f64,
    /// Distance from the interval at which the value is `value_at_margin`; 0 makes the
    /// tolerance an indicator of the interval.
    pub margin: f64,
    /// The shape of the fall-off.
    pub sigmoid: Sigmoid,
    /// The value at distance `margin` (ignored when `margin` is 0).
    pub value_at_margin: f64,
}

impl Tolerance {
    /// dm_control's default `value_at_margin`.
    pub const DEFAULT_VALUE_AT_MARGIN: f64 = 0.1;

    /// `tolerance(·, bounds=(lower, upper), margin, sigmoid, value_at_margin)`.
    ///
    /// # Panics
    /// Where dm_control raises `ValueError`: `lower > upper`, a negative margin, or a
    /// `value_at_margin` outside (0, 1) (or [0, 1) for the cosine, linear and quadratic
    /// sigmoids) when the margin is positive.
    pub fn new(
        (lower, upper): (f64, f64),
        margin: f64,
        sigmoid: Sigmoid,
        value_at_margin: f64,
    ) -> Self {
        assert!(lower <= upper, "Lower bound must be <= upper bound.");
        assert!(margin >= 0.0, "`margin` must be non-negative.");
        if margin > 0.0 {
            let ok = if sigmoid.allows_zero() {
                (0.0..1.0).contains(&value_at_margin)
            } else {
                value_at_margin > 0.0 && value_at_margin < 1.0
            };
            assert!(
                ok,
                "`value_at_1` out of range for the {} sigmoid, got {value_at_margin}",
                sigmoid.name()
            );
        }
        Self {
            lower,
            upper,
            margin,
            sigmoid,
            value_at_margin,
        }
    }

    /// `tolerance(·, bounds)` with the defaults: margin 0 (an indicator of the interval).
    pub fn bounds(lower: f64, upper: f64) -> Self {
        Self::new(
            (lower, upper),
            0.0,
            Sigmoid::Gaussian,
            Self::DEFAULT_VALUE_AT_MARGIN,
        )
    }

    /// `tolerance(x, …)` with `x` a scalar (what it returns as a Python float).
    #[inline]
    pub fn scalar(&self, x: f64) -> f64 {
        self.eval(x, np_square_pow)
    }

    /// One element of `tolerance(x, …)` with `x` an array.
    #[inline]
    pub fn element(&self, x: f64) -> f64 {
        self.eval(x, |y| y * y)
    }

    #[inline]
    fn eval(&self, x: f64, sq: fn(f64) -> f64) -> f64 {
        let in_bounds = self.lower <= x && x <= self.upper;
        if in_bounds {
            return 1.0;
        }
        if self.margin == 0.0 {
            return 0.0;
        }
        let d = if x < self.lower {
            self.lower - x
        } else {
            x - self.upper
        } / self.margin;
        self.sigmoid.eval(d, self.value_at_margin, sq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::File;
    use std::io::BufReader;
    use std::path::PathBuf;

    use ndarray::Array1;
    use ndarray_npy::NpzReader;

    /// Largest accepted difference from dm_control's value.
    const TOL: f64 = 1e-12;

    #[test]
    fn matches_dm_control_on_every_sigmoid_and_case() {
        let dir: PathBuf = [env!("CARGO_MANIFEST_DIR"), "tests", "data", "dmc"]
            .iter()
            .collect();
        let meta: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("tolerance.json")).expect("tolerance.json"),
        )
        .unwrap();
        assert_eq!(meta["versions"]["dm-control"], "1.0.50");
        let file = File::open(dir.join("tolerance.npz")).expect("tolerance.npz");
        let mut npz = NpzReader::new(BufReader::new(file)).unwrap();
        let x: Array1<f64> = npz.by_name("x").unwrap();
        let cases = meta["cases"].as_object().unwrap();
        let (mut values, mut exact, mut max_dev) = (0usize, 0usize, 0.0f64);
        let mut sigmoids_seen = std::collections::BTreeSet::new();
        for (key, case) in cases {
            let sigmoid = Sigmoid::ALL
                .into_iter()
                .find(|s| s.name() == case["sigmoid"])
                .unwrap_or_else(|| panic!("{key}: unknown sigmoid {}", case["sigmoid"]));
            sigmoids_seen.insert(sigmoid.name());
            let b = case["bounds"].as_array().unwrap();
            let t = Tolerance::new(
                (b[0].as_f64().unwrap(), b[1].as_f64().unwrap()),
                case["margin"].as_f64().unwrap(),
                sigmoid,
                case["value_at_margin"].as_f64().unwrap(),
            );
            for (path, f) in [
                ("scalar", Tolerance::scalar as fn(&Tolerance, f64) -> f64),
                ("array", Tolerance::element),
            ] {
                let want: Array1<f64> = npz.by_name(&format!("{path}_{key}")).unwrap();
                assert_eq!(want.len(), x.len());
                for (&xi, &w) in x.iter().zip(&want) {
                    let got = f(&t, xi);
                    let dev = (got - w).abs();
                    assert!(
                        dev <= TOL,
                        "{key} ({path}) at x = {xi}: {got} vs dm_control {w}"
                    );
                    max_dev = max_dev.max(dev);
                    exact += usize::from(got.to_bits() == w.to_bits());
                    values += 1;
                }
            }
        }
        assert_eq!(sigmoids_seen.len(), Sigmoid::ALL.len());
        eprintln!("tolerance: {values} values, {exact} bit-exact, max |dev| {max_dev:e}");
    }

    #[test]
    fn bounds_and_margin() {
        let t = Tolerance::bounds(0.5, 1.0);
        assert_eq!(
            [0.49, 0.5, 0.75, 1.0, 1.01].map(|x| t.scalar(x)),
            [0.0, 1.0, 1.0, 1.0, 0.0]
        );
        let g = Tolerance::new((0.0, 0.0), 2.0, Sigmoid::Gaussian, 0.1);
        assert_eq!(g.scalar(0.0), 1.0);
        assert!((g.scalar(2.0) - 0.1).abs() < 1e-15);
        assert!((g.element(-2.0) - 0.1).abs() < 1e-15);
        assert!(g.scalar(f64::NAN).is_nan());
    }

    #[test]
    #[should_panic(expected = "Lower bound must be <= upper bound.")]
    fn inverted_bounds_panic() {
        Tolerance::bounds(1.0, 0.0);
    }

    #[test]
    #[should_panic(expected = "out of range for the gaussian sigmoid")]
    fn gaussian_needs_a_positive_value_at_margin() {
        Tolerance::new((0.0, 0.0), 1.0, Sigmoid::Gaussian, 0.0);
    }
}
