//! GAMA-PA hyper-parameters (`[gama_pa]` in a run config): the baseline of Kim et al. (ICML
//! 2020, "Domain Adaptive Imitation Learning"). The algorithm that uses them is
//! `dail_learner::gama_pa`; `docs/gama-pa.md` gives the reason for every default.

use serde::{Deserialize, Serialize};

use crate::error::CommonError;

/// Every GAMA-PA hyper-parameter. Network sizes and the discriminator's learning rate are the
/// original's (φ, ψ, D 2×64, dynamics model 3×64, batch 256, D lr 1e-3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GamaPaConfig {
    /// Hidden widths of the state map φ (learner state → expert state; original: `[64, 64]`).
    pub state_map_hidden: Vec<usize>,
    /// Hidden widths of the action map ψ (expert action → learner action; original:
    /// `[64, 64]`).
    pub action_map_hidden: Vec<usize>,
    /// Hidden widths of the discriminator on expert-domain transitions (s, a, s') (original:
    /// `[64, 64]`).
    pub discriminator_hidden: Vec<usize>,
    /// Hidden widths of the learner-domain dynamics model (s, a) → s' − s (original:
    /// `[64, 64, 64]`).
    pub dynamics_hidden: Vec<usize>,
    /// Rows per minibatch of every network (original: 256).
    pub batch: usize,
    /// Adam learning rate of the discriminator (original: 1e-3).
    pub d_lr: f32,
    /// Adam learning rate of φ and ψ (not given by the original paper).
    pub map_lr: f32,
    /// Adam learning rate of the dynamics model.
    pub dynamics_lr: f32,
    /// Minibatch steps of dynamics-model pre-training (before the alignment).
    pub dynamics_steps: usize,
    /// Alignment iterations; each is one discriminator step and one φ/ψ step.
    pub iterations: usize,
    /// Weight of ψ's action-reconstruction term: ψ(π_E(φ(s))) against the learner-domain
    /// alignment action (squared error for continuous actions, cross-entropy for discrete ones).
    /// 0 trains the maps on the adversarial loss alone.
    pub reconstruction_weight: f32,
    /// Uniform-random env steps collected in the learner domain for the dynamics model, on top of
    /// the learner-domain alignment transitions.
    pub random_steps: usize,
}

impl Default for GamaPaConfig {
    fn default() -> Self {
        Self {
            state_map_hidden: vec![64, 64],
            action_map_hidden: vec![64, 64],
            discriminator_hidden: vec![64, 64],
            dynamics_hidden: vec![64, 64, 64],
            batch: 256,
            d_lr: 1e-3,
            map_lr: 1e-4,
            dynamics_lr: 1e-3,
            dynamics_steps: 3000,
            iterations: 5000,
            reconstruction_weight: 1.0,
            random_steps: 20_000,
        }
    }
}

impl GamaPaConfig {
    /// Checks every value, naming the key under `[gama_pa]`.
    pub fn validate(&self) -> Result<(), CommonError> {
        let bad = |msg: String| {
            Err(CommonError::Config {
                origin: "config".into(),
                msg: format!("`gama_pa.{msg}"),
            })
        };
        for (name, v) in [
            ("d_lr", self.d_lr),
            ("map_lr", self.map_lr),
            ("dynamics_lr", self.dynamics_lr),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name}` must be positive and finite, got {v}"));
            }
        }
        if !(self.reconstruction_weight.is_finite() && self.reconstruction_weight >= 0.0) {
            return bad(format!(
                "reconstruction_weight` must be >= 0, got {}",
                self.reconstruction_weight
            ));
        }
        for (name, v) in [
            ("batch", self.batch),
            ("iterations", self.iterations),
            ("dynamics_steps", self.dynamics_steps),
        ] {
            if v == 0 {
                return bad(format!("{name}` must be positive"));
            }
        }
        for (name, h) in [
            ("state_map_hidden", &self.state_map_hidden),
            ("action_map_hidden", &self.action_map_hidden),
            ("discriminator_hidden", &self.discriminator_hidden),
            ("dynamics_hidden", &self.dynamics_hidden),
        ] {
            if h.contains(&0) {
                return bad(format!("{name}` has a zero width: {h:?}"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_originals_and_valid() {
        let c = GamaPaConfig::default();
        assert_eq!(c.state_map_hidden, [64, 64]);
        assert_eq!(c.dynamics_hidden, [64, 64, 64]);
        assert_eq!((c.batch, c.d_lr), (256, 1e-3));
        c.validate().unwrap();
        let bad = GamaPaConfig {
            map_lr: 0.0,
            ..c.clone()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("gama_pa.map_lr"));
        let bad = GamaPaConfig {
            dynamics_hidden: vec![64, 0],
            ..c
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("dynamics_hidden"));
    }
}
