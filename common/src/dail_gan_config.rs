//! DAIL-GAN hyper-parameters (`[dail_gan]` and `[gail]` in a run config). The algorithm that
//! uses them is `dail_learner::dail_gan`; `docs/dail-gan.md` gives the reason for every default.

use crate::error::CommonError;
use crate::nn::Activation;
use serde::{Deserialize, Serialize};

/// Every DAIL-GAN hyper-parameter, with the defaults of the module docs (Table 2, low-dim).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DailGanConfig {
    /// Adam learning rate of F, G and D (§ 5.1.3: 0.0003).
    pub lr: f32,
    /// λ in `L = L_GAN − λ·L_F` (eq. 9): weight of feature alignment; not given in the paper.
    pub lambda: f32,
    /// Hidden activation of all three networks: `tanh` or `relu` (not given in the paper).
    pub activation: HiddenActivation,
    /// Hidden widths of F (Table 2: `[32, 32]`, high-dim `[128, 128]`).
    pub feature_hidden: Vec<usize>,
    /// Feature dimension `k`, F's output (Table 2: 16, high-dim 64).
    pub feature_dim: usize,
    /// Hidden widths of G (Table 2: `[32, 32]`, high-dim `[128, 64]`).
    pub generator_hidden: Vec<usize>,
    /// Hidden widths of D (Table 2: `[32, 32]`, high-dim `[128, 64]`).
    pub discriminator_hidden: Vec<usize>,
    /// How F takes state–action rows of two domains of different sizes.
    pub input_mode: InputMode,
    /// `shared` input mode only: append a domain flag (0 expert, 1 learner) to F's input.
    pub domain_flag: bool,
    /// Normalise observations by running mean/variance per F input slot (clip ±10).
    pub normalize_obs: bool,
    /// How G's logits become a discrete learner action that F can take.
    pub discrete_actions: DiscreteActionMode,
    /// Temperature τ of the (Gumbel-)softmax relaxation of discrete actions.
    pub temperature: f32,
    /// How expert and learner time steps are paired in `L_F` (eq. 5).
    pub pairing: Pairing,
    /// Which learner-side features enter the GAN term of D and (adversarial) F/G.
    pub gan_learner: GanLearner,
    /// What F (and G) do with the GAN term.
    pub feature_objective: FeatureObjective,
    /// The reward form returned by `DailGan::reward` (dail-learner).
    pub reward: RewardForm,
    /// Divide rewards by the batch's root mean square (not centred, so signs survive).
    pub normalize_reward: bool,
    /// What a terminated episode is worth after its last step: `none` (nothing, the usual
    /// cut) or `absorbing` (the episode stays in an absorbing state that keeps paying the
    /// last row's reward, so that row's reward becomes `r / (1 − γ)`). `absorbing` makes the
    /// policy's objective invariant to adding a constant to every reward: surviving is then
    /// neither paid (positive rewards) nor punished (negative rewards) by itself.
    pub terminal_reward: TerminalReward,
    /// D minibatch steps per `DailGan::train` call.
    pub d_steps: usize,
    /// F/G minibatch steps per `DailGan::train` call (interleaved with D's, F/G first).
    pub fg_steps: usize,
    /// Rows per minibatch, per domain (a smaller batch is used whole).
    pub minibatch: usize,
    /// D's targets become ε (expert rows) and 1 − ε (learner rows); 0 = off, must be < 0.5.
    pub label_smoothing: f32,
    /// Weight of a Bernoulli-entropy bonus on D's outputs (as SB2's GAIL `entcoeff`); 0 = off.
    pub d_entropy_coef: f32,
}

impl Default for DailGanConfig {
    fn default() -> Self {
        Self {
            lr: 3e-4,
            lambda: 1.0,
            activation: HiddenActivation::Tanh,
            feature_hidden: vec![32, 32],
            feature_dim: 16,
            generator_hidden: vec![32, 32],
            discriminator_hidden: vec![32, 32],
            input_mode: InputMode::Auto,
            domain_flag: true,
            normalize_obs: true,
            discrete_actions: DiscreteActionMode::StraightThrough,
            temperature: 1.0,
            pairing: Pairing::SameStep,
            gan_learner: GanLearner::Both,
            feature_objective: FeatureObjective::Adversarial,
            reward: RewardForm::NegLogD,
            normalize_reward: false,
            terminal_reward: TerminalReward::None,
            d_steps: 2,
            fg_steps: 2,
            minibatch: 256,
            label_smoothing: 0.0,
            d_entropy_coef: 0.0,
        }
    }
}

impl DailGanConfig {
    /// Same-domain GAIL (Ho & Ermon 2016) on this machinery: F is trained with D
    /// (`cooperative`), so F∘D is one discriminator on (s, a); no L_F (`lambda = 0`), no domain
    /// flag (it would give the label away), only rollout features in the GAN term. The reward is
    /// the discriminator logit `log D' − log(1 − D')` (`sign_neutral`), as the `imitation`
    /// library's GAIL: a strictly positive `−log D` pays for surviving and made GAIL stall at
    /// Acrobot's time limit on 3 of 5 seeds. Terminations are absorbing
    /// ([`TerminalReward::Absorbing`], as in DAC, Kostrikov et al. 2019), so the logit's sign
    /// pays neither for surviving nor for ending early, and D takes 20 steps per update. These
    /// three were chosen on seeds 100–104, which no report uses, by `scripts/gail_sweep.py`
    /// (`docs/dail-gan.md`, *The same-domain GAIL baseline*): 20 D steps scored highest, 10 a
    /// hair below, 2 or 5 and non-absorbing terminations clearly lower.
    pub fn gail() -> Self {
        Self {
            reward: RewardForm::SignNeutral,
            terminal_reward: TerminalReward::Absorbing,
            d_steps: 20,
            lambda: 0.0,
            domain_flag: false,
            input_mode: InputMode::Shared,
            gan_learner: GanLearner::Rollout,
            feature_objective: FeatureObjective::Cooperative,
            ..Self::default()
        }
    }

    /// The defaults with Table 2's high-dimensional sizes (Door, Hammer):
    /// F `-128-128-64`, G `-128-64-`, D `-128-64-1`.
    pub fn high_dim() -> Self {
        Self {
            feature_hidden: vec![128, 128],
            feature_dim: 64,
            generator_hidden: vec![128, 64],
            discriminator_hidden: vec![128, 64],
            ..Self::default()
        }
    }

    /// Checks the values that would make training meaningless or numerically invalid, naming
    /// the keys under `[dail_gan]`.
    pub fn validate(&self) -> Result<(), CommonError> {
        self.validate_as("dail_gan")
    }

    /// [`DailGanConfig::validate`] for the copy of this config under `[section]` (`gail`).
    pub fn validate_as(&self, section: &str) -> Result<(), CommonError> {
        let bad = |msg: String| {
            Err(CommonError::Config {
                origin: "config".into(),
                msg: format!("`{section}.{msg}"),
            })
        };
        for (name, v) in [("lr", self.lr), ("temperature", self.temperature)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name}` must be positive and finite, got {v}"));
            }
        }
        if !(self.lambda.is_finite() && self.lambda >= 0.0) {
            return bad(format!("lambda` must be >= 0, got {}", self.lambda));
        }
        if !(0.0..0.5).contains(&self.label_smoothing) {
            return bad(format!(
                "label_smoothing` must be in [0, 0.5), got {}",
                self.label_smoothing
            ));
        }
        if !(self.d_entropy_coef.is_finite() && self.d_entropy_coef >= 0.0) {
            return bad(format!(
                "d_entropy_coef` must be >= 0, got {}",
                self.d_entropy_coef
            ));
        }
        for (name, v) in [
            ("feature_dim", self.feature_dim),
            ("minibatch", self.minibatch),
        ] {
            if v == 0 {
                return bad(format!("{name}` must be positive"));
            }
        }
        let hidden = [
            ("feature_hidden", &self.feature_hidden),
            ("generator_hidden", &self.generator_hidden),
            ("discriminator_hidden", &self.discriminator_hidden),
        ];
        for (name, h) in hidden {
            if h.contains(&0) {
                return bad(format!("{name}` has a zero width: {h:?}"));
            }
        }
        Ok(())
    }
}

/// Hidden-layer nonlinearity of F, G and D.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HiddenActivation {
    /// Hyperbolic tangent.
    Tanh,
    /// Rectified linear unit.
    Relu,
}

impl HiddenActivation {
    /// The network activation.
    pub fn nn(self) -> Activation {
        match self {
            Self::Tanh => Activation::Tanh,
            Self::Relu => Activation::Relu,
        }
    }
}

/// How F's input row is laid out for the two domains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputMode {
    /// `shared` when both domains have identical dimensions, else `disjoint`.
    Auto,
    /// Both domains zero-padded into the same slots `[s | a | flag]`.
    Shared,
    /// Each domain in its own slots `[s_E | a_E | s_L | a_L]` (a per-domain first layer).
    Disjoint,
}

/// How G produces a discrete learner action that F can take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiscreteActionMode {
    /// Probabilities `softmax(ℓ/τ)` (deterministic, soft).
    Softmax,
    /// A relaxed sample `softmax((ℓ + g)/τ)`, `g` Gumbel(0, 1) noise.
    GumbelSoftmax,
    /// The one-hot of `argmax(ℓ + g)` forward, the Gumbel-softmax gradient backward.
    StraightThrough,
}

/// How each expert row `(s_E^t, a_E^t)` gets the learner state `s_L^t` of eq. 5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pairing {
    /// A learner row with the same step index `t` (the nearest index present if none).
    SameStep,
    /// The learner row with the nearest episode progress `t / (T − 1)`.
    Progress,
    /// A uniformly random learner row.
    Random,
}

/// Learner-side features of the GAN term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GanLearner {
    /// Rollout features `F(s_L, a_L)` (eq. 6).
    Rollout,
    /// Generated features `F(s_L^t, G(f_E))` (eq. 7).
    Generated,
    /// Both, each with weight ½.
    Both,
}

/// What F and G do with the GAN term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureObjective {
    /// Eqs. 8–10: F and G maximise `L_GAN − λ·L_F` (they try to fool D).
    Adversarial,
    /// § 4.3's prose: F minimises D's cross-entropy on expert vs rollout rows plus `λ·L_F`
    /// (domain-specific and domain-shared features); G minimises `λ·L_F` only.
    Cooperative,
}

/// What a terminated learner episode earns after its last step (see
/// [`DailGanConfig::terminal_reward`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminalReward {
    /// Nothing: the return ends with the episode.
    None,
    /// An absorbing state repeating the last row's reward forever: that row earns `r / (1 − γ)`.
    Absorbing,
}

/// Form of the reward for learner rows; `z` is D's logit of `P(learner | f)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardForm {
    /// The paper's `−log D(f) = softplus(−z)`, always positive.
    NegLogD,
    /// `log D' − log(1 − D') = −z`, with `D' = P(expert | f)`; either sign.
    SignNeutral,
    /// `log D' = −softplus(z)`, always negative.
    LogExpert,
}
