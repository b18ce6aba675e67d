//! Running observation statistics (Welford / Chan parallel update, as SB3's `RunningMeanStd`).
//!
//! The learner owns the statistics and updates them from every accepted batch; it broadcasts a
//! snapshot with each weights version, and both sides normalise with that same f32 snapshot, so
//! the log-probabilities an actor reports are exactly those the learner recomputes. DAIL-GAN
//! keeps one too, over its discriminator's input slots, and normalises with it in f64
//! ([`RunningMeanStd::normalize`]); its slots fill from two domains at different rates, so every
//! dimension keeps its own count.

use serde::{Deserialize, Serialize};

/// The variance floor: `x` normalises to `(x − mean) / sqrt(var + VAR_EPS)`.
pub const VAR_EPS: f64 = 1e-8;

/// Mean and variance over everything seen so far, per dimension.
///
/// Serialised as `{mean, var, count}` with one count per dimension; a single number for
/// `count` (the form of checkpoints written before per-dimension counts) is read as that count
/// for every dimension. A stored form whose three lists differ in length is refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Stored")]
pub struct RunningMeanStd {
    /// Per-dimension mean.
    pub mean: Vec<f64>,
    /// Per-dimension (population) variance.
    pub var: Vec<f64>,
    /// Samples folded into each dimension (from [`RunningMeanStd::new`]: a tiny epsilon first,
    /// as SB3).
    pub count: Vec<f64>,
}

/// The serialised form, which may hold one count for all dimensions.
#[derive(Deserialize)]
struct Stored {
    mean: Vec<f64>,
    var: Vec<f64>,
    count: StoredCount,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum StoredCount {
    All(f64),
    PerDim(Vec<f64>),
}

impl TryFrom<Stored> for RunningMeanStd {
    type Error = &'static str;

    fn try_from(s: Stored) -> Result<Self, Self::Error> {
        let count = match s.count {
            StoredCount::All(c) => vec![c; s.mean.len()],
            StoredCount::PerDim(c) => c,
        };
        let rms = Self {
            mean: s.mean,
            var: s.var,
            count,
        };
        if rms.has_dim(rms.dim()) {
            Ok(rms)
        } else {
            Err("running statistics whose mean, var and count differ in length")
        }
    }
}

impl RunningMeanStd {
    /// Zero mean, unit variance, count 1e-4 (SB3's prior).
    pub fn new(dim: usize) -> Self {
        Self::with_count(dim, 1e-4)
    }

    /// Zero mean, unit variance, `count` prior samples in every dimension (0: the first batch
    /// alone sets the statistics).
    pub fn with_count(dim: usize, count: f64) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: vec![count; dim],
        }
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Whether mean, variance and count all have `dim` entries.
    pub fn has_dim(&self, dim: usize) -> bool {
        self.mean.len() == dim && self.var.len() == dim && self.count.len() == dim
    }

    /// Folds in `rows` rows of all dimensions (row stride `stride`, first `dim` values read).
    pub fn update_strided(&mut self, data: &[f32], stride: usize, rows: usize) {
        self.update_dims(0, self.dim(), data, stride, rows);
    }

    /// Folds in `rows` rows of `width` values (row `r` at `data[r * stride..][..width]`) into
    /// dimensions `first..first + width`; the other dimensions are untouched.
    pub fn update_dims(
        &mut self,
        first: usize,
        width: usize,
        data: &[f32],
        stride: usize,
        rows: usize,
    ) {
        if rows == 0 {
            return;
        }
        let n = rows as f64;
        let mut bmean = vec![0.0f64; width];
        for r in 0..rows {
            let row = &data[r * stride..r * stride + width];
            for (m, &x) in bmean.iter_mut().zip(row) {
                *m += f64::from(x);
            }
        }
        bmean.iter_mut().for_each(|m| *m /= n);
        let mut bvar = vec![0.0f64; width];
        for r in 0..rows {
            let row = &data[r * stride..r * stride + width];
            for ((v, &x), m) in bvar.iter_mut().zip(row).zip(&bmean) {
                let d = f64::from(x) - m;
                *v += d * d;
            }
        }
        bvar.iter_mut().for_each(|v| *v /= n);
        for (j, (bm, bv)) in bmean.into_iter().zip(bvar).enumerate() {
            let i = first + j;
            let c = self.count[i];
            let tot = c + n;
            let delta = bm - self.mean[i];
            let m_a = self.var[i] * c;
            let m_b = bv * n;
            let m2 = m_a + m_b + delta * delta * c * n / tot;
            self.mean[i] += delta * n / tot;
            self.var[i] = m2 / tot;
            self.count[i] = tot;
        }
    }

    /// `x` in dimension `i` normalised in f64, `(x − mean) / sqrt(var + VAR_EPS)`, then
    /// clipped to `±clip` in f32.
    pub fn normalize(&self, i: usize, x: f32, clip: f32) -> f32 {
        let z = (f64::from(x) - self.mean[i]) / (self.var[i] + VAR_EPS).sqrt();
        (z as f32).clamp(-clip, clip)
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
    fn dimensions_keep_their_own_counts() {
        // Dims 0..2 get two rows of one source, dims 1..3 one more row of another: dim 1 pools
        // three rows, the others keep theirs.
        let mut rms = RunningMeanStd::with_count(3, 0.0);
        rms.update_dims(0, 2, &[1.0, 2.0, 3.0, 4.0], 2, 2);
        rms.update_dims(1, 2, &[9.0, 7.0], 2, 1);
        assert_eq!(rms.count, vec![2.0, 3.0, 1.0]);
        assert_eq!(rms.mean, vec![2.0, 5.0, 7.0]);
        assert!((rms.var[1] - 26.0 / 3.0).abs() < 1e-12, "{}", rms.var[1]);
        assert_eq!(rms.var[2], 0.0);
        assert_eq!(
            rms.normalize(0, 3.0, 10.0),
            (1.0 / (1.0f64 + VAR_EPS).sqrt()) as f32
        );
        assert_eq!(rms.normalize(2, 8.0, 10.0), 10.0);
    }

    #[test]
    fn reads_one_count_for_all_dimensions() {
        let old = r#"{"mean": [1.0, 2.0], "var": [0.5, 0.25], "count": 7.0}"#;
        let rms: RunningMeanStd = serde_json::from_str(old).unwrap();
        assert_eq!(rms.count, vec![7.0, 7.0]);
        let back: RunningMeanStd =
            serde_json::from_value(serde_json::to_value(&rms).unwrap()).unwrap();
        assert_eq!(back, rms);
        let short = r#"{"mean": [1.0, 2.0], "var": [0.5], "count": [1.0, 1.0]}"#;
        let err = serde_json::from_str::<RunningMeanStd>(short).unwrap_err();
        assert!(err.to_string().contains("differ in length"), "{err}");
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
