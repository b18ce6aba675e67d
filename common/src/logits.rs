//! Functions of logits, in one place: the logistic pair (`sigmoid`, `softplus`) of a binary
//! logit, and `softmax`, its backward pass, `log_sum_exp` and `argmax` of a row of categorical
//! logits. The policy, DAIL-GAN/GAIL's discriminator and GAMA-PA all use these, so they agree
//! to the bit.

/// `ln(1 + eˣ)`, stable for all `x`.
pub fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// `1 / (1 + e⁻ˣ)`, stable for all `x`.
pub fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// `ln Σ eᶻ`, shifted by the maximum so it does not overflow.
pub fn log_sum_exp(z: &[f32]) -> f32 {
    let m = z.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    m + z.iter().map(|&x| (x - m).exp()).sum::<f32>().ln()
}

/// Replaces a row of logits by its softmax (shifted by the maximum).
pub fn softmax_in_place(v: &mut [f32]) {
    let max = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0f32;
    for x in v.iter_mut() {
        *x = (*x - max).exp();
        sum += *x;
    }
    v.iter_mut().for_each(|x| *x /= sum);
}

/// Backward of a row-wise softmax `p = softmax(z / τ)` over rows of width `w`: from `∂L/∂p`
/// (`g`) to `∂L/∂z`, `scale · p ⊙ (g − ⟨p, g⟩)` with `scale = 1/τ` (1 for a plain softmax).
pub fn softmax_backward(p: &[f32], g: &[f32], w: usize, scale: f32) -> Vec<f32> {
    let mut out = vec![0.0; p.len()];
    for ((o, p), g) in out.chunks_mut(w).zip(p.chunks(w)).zip(g.chunks(w)) {
        let dot: f32 = g.iter().zip(p).map(|(a, b)| a * b).sum();
        for ((ok, &gk), &pk) in o.iter_mut().zip(g).zip(p) {
            *ok = scale * pk * (gk - dot);
        }
    }
    out
}

/// Index of the largest entry (the first of equal ones; 0 for an empty row).
pub fn argmax(z: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in z.iter().enumerate() {
        if x > z[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logistic_pair_is_stable_and_consistent() {
        for &x in &[-800.0, -30.0, -1.5, 0.0, 0.7, 30.0, 800.0] {
            let (s, sp) = (sigmoid(x), softplus(x));
            assert!(s.is_finite() && sp.is_finite(), "{x}");
            // σ(x) + σ(−x) = 1 and softplus(x) − softplus(−x) = x.
            assert!((s + sigmoid(-x) - 1.0).abs() < 1e-12, "{x}");
            assert!((sp - softplus(-x) - x).abs() < 1e-9, "{x}");
        }
        assert_eq!(sigmoid(0.0), 0.5);
        assert!((softplus(0.0) - 2f64.ln()).abs() < 1e-15);
    }

    #[test]
    fn softmax_matches_log_sum_exp_and_its_backward_matches_differences() {
        let z = [0.3f32, -1.2, 2.0, 0.0];
        let mut p = z;
        softmax_in_place(&mut p);
        let lse = log_sum_exp(&z);
        for (pi, zi) in p.iter().zip(z) {
            assert!((pi - (zi - lse).exp()).abs() < 1e-6);
        }
        assert_eq!(argmax(&p), 2);
        // ∂(Σ gₖ pₖ)/∂zⱼ by central differences against the closed form (τ = 2).
        let (g, tau) = ([0.5f32, -1.0, 0.25, 2.0], 2.0f32);
        let f = |zs: &[f32]| -> f64 {
            let mut q: Vec<f32> = zs.iter().map(|v| v / tau).collect();
            softmax_in_place(&mut q);
            q.iter().zip(g).map(|(a, b)| f64::from(a * b)).sum()
        };
        let mut q: Vec<f32> = z.iter().map(|v| v / tau).collect();
        softmax_in_place(&mut q);
        let back = softmax_backward(&q, &g, 4, 1.0 / tau);
        for j in 0..4 {
            let (mut hi, mut lo) = (z, z);
            hi[j] += 1e-2;
            lo[j] -= 1e-2;
            let num = (f(&hi) - f(&lo)) / 2e-2;
            assert!(
                (f64::from(back[j]) - num).abs() < 1e-3,
                "{j}: {} {num}",
                back[j]
            );
        }
    }

    #[test]
    fn argmax_takes_the_first_of_equal_entries() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, -2.0]), 1);
        assert_eq!(argmax(&[f32::NEG_INFINITY; 3]), 0);
        assert_eq!(argmax(&[]), 0);
    }
}
