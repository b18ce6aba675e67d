//! GWIL hyper-parameters (`[gwil]` in a run config, `--algo gwil`): Gromov–Wasserstein
//! imitation learning (Fickinger, Cohen, Russell, Amos, *Cross-Domain Imitation Learning via
//! Optimal Transport*, ICLR 2022). The algorithm that uses them is `dail_learner::gwil`;
//! `docs/gwil.md` gives the reason for every default. Where the reference code
//! (`facebookresearch/gwil`, `config/imitate.yaml`) has the same key, the default is its value.

use serde::{Deserialize, Serialize};

use crate::error::CommonError;

/// Every GWIL hyper-parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GwilConfig {
    /// The Gromov–Wasserstein solver of each coupling.
    pub solver: GwSolver,
    /// Entropic regularisation ε of `solver = "entropic"` (the reference's `sinkhorn_reg`,
    /// 5e-3), on distance matrices scaled to a maximum of 1.
    pub epsilon: f64,
    /// Most outer iterations of a coupling (POT's defaults: 1000 entropic projections; the
    /// exact solver's 10,000 conditional-gradient steps are used for `solver = "exact"`
    /// whatever this says, as POT does).
    pub max_iter: usize,
    /// Stopping tolerance of the entropic solver (Frobenius change of the coupling, POT's
    /// `tol`, 1e-9).
    pub tol: f64,
    /// Points of a trajectory: the observation alone (`false`) or the observation followed by
    /// the action (`true`, the reference's `gw_include_actions_expert` and
    /// `gw_include_actions_agent`). Continuous actions are clipped to the action bounds (what
    /// the env applies); discrete ones are one-hot.
    pub include_actions: bool,
    /// Which episode of the expert-domain demonstrations is the expert trajectory (the
    /// reference couples every learner episode with one demonstration).
    pub expert_episode: usize,
    /// Every `stride`-th step of a trajectory is a point of its distance matrix (1: every
    /// step, as the reference). A coupling costs O(n²m + nm²) per iteration, so 1000-step
    /// episodes at stride 1 take seconds each; a row between two points gets the reward of the
    /// point at or before it, scaled by `points / steps` so that an episode's rewards still sum
    /// to minus its coupling's GW loss.
    pub stride: usize,
    /// How the per-step rewards `−Σ_i (L ⊗ T)_ij T_ij` are standardised before TRPO sees them.
    pub standardize: GwStandardize,
    /// The weight of each trajectory point in the coupling (both trajectories alike).
    pub weights: GwWeights,
    /// Fused GW (Vayer et al., ICML 2019; not in the GWIL paper): the share α of the GW term
    /// in `(1 − α)·⟨M, T⟩ + α·GW(T)`, where `M` compares the observation coordinates named by
    /// `fused_expert_coords` and `fused_learner_coords` across the domains. 1: plain GWIL.
    /// Below 1 it needs `solver = "exact"` and both coordinate lists. The lists are a
    /// user-given partial correspondence (the same physical quantity in both domains), so a
    /// result with it is not pure cross-domain imitation; say so beside it.
    pub fused_alpha: f64,
    /// Fused GW: observation indices of the expert domain, paired in order with
    /// `fused_learner_coords` (e.g. `[0, 1]`, the pendulum's cos and sin).
    pub fused_expert_coords: Vec<usize>,
    /// Fused GW: observation indices of the learner domain (e.g. `[1, 2]`, the cart-pole's
    /// pole cos and sin). `M_ij` is the squared Euclidean distance between expert point `i`'s
    /// and learner point `j`'s selected coordinates, scaled to a maximum of 1.
    pub fused_learner_coords: Vec<usize>,
    /// Fused GW: a factor for each coordinate of `fused_expert_coords`, applied before the
    /// comparison (empty: every factor 1). It puts quantities of other ranges on one footing
    /// (an angular velocity of up to 9 rad/s beside a cosine: `0.125`) or flips a sign where
    /// the two domains measure an angle from opposite ends.
    pub fused_expert_scale: Vec<f64>,
    /// Fused GW: a factor for each coordinate of `fused_learner_coords` (empty: every factor 1).
    pub fused_learner_scale: Vec<f64>,
}

/// The weights of a trajectory's points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GwWeights {
    /// Every point weighs the same (the reference's `ot.unif`). An expert that swings up in
    /// 50 steps and holds for 950 puts 95 % of its mass on one spot, so the coupling mostly
    /// asks the learner to keep still (anywhere), see `docs/gwil.md`.
    Uniform,
    /// A point weighs its distance to the next point (the last: to the one before), so mass
    /// follows motion and a trajectory is compared by the path it traces, not by where it
    /// rests; a trajectory that never moves falls back to uniform weights.
    ArcLength,
}

/// The solver of a Gromov–Wasserstein coupling (both as POT 0.9.7 computes them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GwSolver {
    /// `ot.gromov.entropic_gromov_wasserstein` (projected gradient, each step a Sinkhorn
    /// problem): the reference's default (`gw_entropic: true`).
    Entropic,
    /// `ot.gromov.gromov_wasserstein`: conditional gradient with exact linear programs.
    Exact,
}

/// How GWIL's rewards are standardised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GwStandardize {
    /// The raw rewards (the reference's default: `gw_normalize: false`).
    None,
    /// `(r − mean) / (1e-5 + std)` over every reward computed so far in the run (the
    /// reference's `gw_normalize`, over its replay buffer).
    All,
    /// `(r − mean) / (1e-5 + std)` over the update's batch (the reference's
    /// `gw_normalize_batch`, over its sampled minibatch; here the on-policy batch).
    Batch,
}

impl Default for GwilConfig {
    fn default() -> Self {
        Self {
            solver: GwSolver::Entropic,
            epsilon: 5e-3,
            max_iter: 1000,
            tol: 1e-9,
            include_actions: true,
            expert_episode: 0,
            stride: 1,
            standardize: GwStandardize::None,
            weights: GwWeights::Uniform,
            fused_alpha: 1.0,
            fused_expert_coords: Vec::new(),
            fused_learner_coords: Vec::new(),
            fused_expert_scale: Vec::new(),
            fused_learner_scale: Vec::new(),
        }
    }
}

impl GwilConfig {
    /// The dm_control swing-up defaults, chosen on seeds 100–104 of `dmc-pendulum-cartpole`
    /// (`docs/gwil.md`): every 5th of 1000 steps (200 points a trajectory: a coupling in
    /// milliseconds instead of seconds), the exact solver (5× cheaper than the entropic one at
    /// that size, and a lower loss), states only (with actions the learner matched the expert's
    /// action pattern and left the pole down).
    pub fn dmc() -> Self {
        Self {
            stride: 5,
            solver: GwSolver::Exact,
            include_actions: false,
            ..Self::default()
        }
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), CommonError> {
        let bad = |msg: String| {
            Err(CommonError::Config {
                origin: "config".into(),
                msg: format!("`gwil.{msg}"),
            })
        };
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return bad(format!(
                "epsilon` must be positive and finite, got {}",
                self.epsilon
            ));
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return bad(format!("tol` must be >= 0 and finite, got {}", self.tol));
        }
        if !(0.0..=1.0).contains(&self.fused_alpha) {
            return bad(format!(
                "fused_alpha` must lie in [0, 1], got {}",
                self.fused_alpha
            ));
        }
        if self.fused_alpha < 1.0 {
            if self.solver != GwSolver::Exact {
                return bad("fused_alpha` below 1 needs `solver = \"exact\"`".into());
            }
            if self.fused_expert_coords.is_empty()
                || self.fused_expert_coords.len() != self.fused_learner_coords.len()
            {
                return bad(format!(
                    "fused_expert_coords` and `fused_learner_coords` must be non-empty and of \
                     one length for fused GW, got {:?} and {:?}",
                    self.fused_expert_coords, self.fused_learner_coords
                ));
            }
        }
        for (name, scale, coords) in [
            (
                "fused_expert_scale",
                &self.fused_expert_scale,
                &self.fused_expert_coords,
            ),
            (
                "fused_learner_scale",
                &self.fused_learner_scale,
                &self.fused_learner_coords,
            ),
        ] {
            if !scale.is_empty() && scale.len() != coords.len() {
                return bad(format!(
                    "{name}` must be empty or have one factor per coordinate ({}), got {scale:?}",
                    coords.len()
                ));
            }
            if let Some(x) = scale.iter().find(|x| !x.is_finite()) {
                return bad(format!("{name}` factors must be finite, got {x}"));
            }
        }
        for (name, v) in [("max_iter", self.max_iter), ("stride", self.stride)] {
            if v == 0 {
                return bad(format!("{name}` must be at least 1"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    /// Fused GW is refused without the exact solver, with unpaired coordinates or with
    /// factors that do not fit them; the `dmc-pendulum-cartpole` task pairs the pole angle and
    /// its velocity by default.
    #[test]
    fn fused_gw_needs_the_exact_solver_and_paired_coordinates() {
        let c = Config::for_task_algo("dmc-pendulum-cartpole", "gwil").unwrap();
        assert_eq!(c.gwil.fused_expert_coords, vec![0, 1, 2]);
        assert_eq!(c.gwil.fused_learner_coords, vec![1, 2, 4]);
        assert_eq!(c.gwil.fused_learner_scale, vec![1.0, 1.0, 0.125]);
        assert_eq!(c.gwil.fused_alpha, 1.0, "plain GWIL unless asked");
        let ok = GwilConfig {
            fused_alpha: 0.5,
            ..c.gwil.clone()
        };
        assert!(ok.validate().is_ok());
        let entropic = GwilConfig {
            solver: GwSolver::Entropic,
            ..ok.clone()
        };
        assert!(entropic
            .validate()
            .unwrap_err()
            .to_string()
            .contains("exact"));
        let unpaired = GwilConfig {
            fused_learner_coords: vec![1],
            ..ok.clone()
        };
        assert!(unpaired.validate().is_err());
        let short_scale = GwilConfig {
            fused_learner_scale: vec![1.0],
            ..ok.clone()
        };
        assert!(short_scale
            .validate()
            .unwrap_err()
            .to_string()
            .contains("fused_learner_scale"));
        let nan_scale = GwilConfig {
            fused_expert_scale: vec![1.0, f64::NAN, 1.0],
            ..ok.clone()
        };
        assert!(nan_scale
            .validate()
            .unwrap_err()
            .to_string()
            .contains("finite"));
        let scaled = GwilConfig {
            fused_expert_scale: vec![-1.0, -1.0, 0.5],
            ..ok.clone()
        };
        assert!(scaled.validate().is_ok());
        let out = GwilConfig {
            fused_alpha: 1.5,
            ..ok
        };
        assert!(out.validate().is_err());
    }
}
