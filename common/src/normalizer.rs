//! Running observation statistics (Welford / Chan parallel update, as SB3's `RunningMeanStd`).
//!
//! The learner owns the statistics and updates them from every accepted batch; it broadcasts a
//! snapshot with each weights version, and both sides normalise with that same f32 snapshot, so
//! the log-probabilities an actor reports are exactly those the learner recomputes.

use serde::{Deserialize, Serialize};

/// Mean and variance over everything seen so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Per-dimension mean.
    pub mean: Vec<f64>,
    /// Per-dimension (population) variance.
    pub var: Vec<f64>,
    /// Number of samples folded in (starts at a tiny epsilon, as SB3).
    pub count: f64,
}

impl RunningMeanStd {
    /// Zero mean, unit variance, count 1e-4.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Folds in `batch` rows of `dim` values each (row stride `stride`, first `dim` read).
    pub fn update_strided(&mut self, data: &[f32], stride: usize, rows: usize) {
        let dim = self.mean.len();
        if rows == 0 {
            return;
        }
        let n = rows as f64;
        let mut bmean = vec![0.0f64; dim];
        for r in 0..rows {
            let row = &data[r * stride..r * stride + dim];
            for (m, &x) in bmean.iter_mut().zip(row) {
                *m += f64::from(x);
            }
        }
        bmean.iter_mut().for_each(|m| *m /= n);
        let mut bvar = vec![0.0f64; dim];
        for r in 0..rows {
            let row = &data[r * stride..r * stride + dim];
            for ((v, &x), m) in bvar.iter_mut().zip(row).zip(&bmean) {
                let d = f64::from(x) - m;
                *v += d * d;
            }
        }
        bvar.iter_mut().for_each(|v| *v /= n);
        let tot = self.count + n;
        for i in 0..dim {
            let delta = bmean[i] - self.mean[i];
            let m_a = self.var[i] * self.count;
            let m_b = bvar[i] * n;
            let m2 = m_a + m_b + delta * delta * self.count * n / tot;
            self.mean[i] += delta * n / tot;
            self.var[i] = m2 / tot;
        }
        self.count = tot;
    }

    /// The f32 snapshot broadcast to actors.
    pub fn snapshot(&self, clip: f32, enabled: bool) -> ObsNormalizer {
        let dim = self.mean.len();
        if !enabled {
            return ObsNormalizer::identity(dim);
        }
        ObsNormalizer {
            mean: self.mean.iter().map(|&m| m as f32).collect(),
            var: self.var.iter().map(|&v| v as f32).collect(),
            clip,
        }
    }
}

/// A fixed normalisation `clip((x − mean) / sqrt(var + 1e-8))`, identical on both sides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// Per-dimension mean.
    pub mean: Vec<f32>,
    /// Per-dimension variance.
    pub var: Vec<f32>,
    /// Clip bound after normalisation (∞ disables clipping). JSON has no ∞: serde_json writes
    /// it as `null`, which reads back as ∞.
    #[serde(deserialize_with = "clip_or_infinity")]
    pub clip: f32,
}

/// A clip bound: a number, or `null` for ∞ (what serde_json writes for a non-finite float).
fn clip_or_infinity<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::INFINITY))
}

impl ObsNormalizer {
    /// The identity map (mean 0, var 1 − 1e-8, no clip).
    pub fn identity(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0 - 1e-8; dim],
            clip: f32::INFINITY,
        }
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Normalises one observation into `out`.
    #[inline]
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        for i in 0..self.mean.len() {
            let z = (x[i] - self.mean[i]) / (self.var[i] + 1e-8).sqrt();
            out[i] = z.clamp(-self.clip, self.clip);
        }
    }

    /// Normalises `rows` observations read with row stride `stride` into a dense matrix.
    pub fn apply_strided(
        &self,
        data: &[f32],
        stride: usize,
        offset: usize,
        rows: usize,
    ) -> Vec<f32> {
        let d = self.dim();
        let mut out = vec![0.0; rows * d];
        for r in 0..rows {
            let s = r * stride + offset;
            self.apply(&data[s..s + d], &mut out[r * d..(r + 1) * d]);
        }
        out
    }

    /// Writes mean then variance (the wire order) into `out` (len `2 * dim`).
    pub fn write_to(&self, out: &mut [f32]) {
        let d = self.dim();
        out[..d].copy_from_slice(&self.mean);
        out[d..2 * d].copy_from_slice(&self.var);
    }

    /// Reads the wire order back.
    pub fn read_from(data: &[f32], dim: usize, clip: f32) -> Self {
        Self {
            mean: data[..dim].to_vec(),
            var: data[dim..2 * dim].to_vec(),
            clip,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_two_pass_statistics() {
        let data: Vec<f32> = (0..300)
            .map(|i| ((i * 37) % 101) as f32 * 0.1 - 3.0)
            .collect();
        let mut rms = RunningMeanStd::new(3);
        // Two batches folded in give the statistics of the whole.
        rms.update_strided(&data[..150], 3, 50);
        rms.update_strided(&data[150..], 3, 50);
        for d in 0..3 {
            let col: Vec<f64> = (0..100).map(|r| f64::from(data[r * 3 + d])).collect();
            let m = col.iter().sum::<f64>() / 100.0;
            let v = col.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 100.0;
            assert!((rms.mean[d] - m).abs() < 1e-5, "{} {}", rms.mean[d], m);
            assert!((rms.var[d] - v).abs() < 1e-4, "{} {}", rms.var[d], v);
        }
    }

    #[test]
    fn snapshot_normalises_and_clips() {
        let mut rms = RunningMeanStd::new(1);
        rms.update_strided(&[1.0, 3.0], 1, 2);
        let n = rms.snapshot(0.5, true);
        let mut out = [0.0];
        n.apply(&[3.0], &mut out);
        assert_eq!(out[0], 0.5);
        let id = rms.snapshot(10.0, false);
        id.apply(&[3.0], &mut out);
        assert!((out[0] - 3.0).abs() < 1e-6);
    }

    /// The identity's infinite clip goes through JSON (as `null`) and comes back.
    #[test]
    fn json_round_trip_keeps_an_infinite_clip() {
        for n in [
            ObsNormalizer::identity(2),
            RunningMeanStd::new(2).snapshot(5.0, true),
        ] {
            let text = serde_json::to_string(&n).unwrap();
            let back: ObsNormalizer = serde_json::from_str(&text).unwrap();
            assert_eq!(back, n, "{text}");
        }
        assert!(serde_json::to_string(&ObsNormalizer::identity(1))
            .unwrap()
            .contains("\"clip\":null"));
    }
}
