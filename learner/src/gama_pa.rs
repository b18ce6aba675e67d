//! GAMA-PA (Kim et al., ICML 2020, "Domain Adaptive Imitation Learning"), the paper's second
//! baseline, top to bottom: align the two MDPs, then adapt zero-shot. `docs/gama-pa.md` gives
//! every choice and its reason.
//!
//! Notation: `x` is the learner domain, `y` the expert domain; `z` a normalised observation.
//!
//! 1. **Data.** Expert-domain transitions come from the expert-domain demonstrations; learner-
//!    domain alignment rows from the learner-domain demonstrations. The learner-domain dynamics
//!    model also learns from exploration transitions that the actors collect with the untrained
//!    (near-uniform) policy, `run.total_env_steps` of them ([`GamaPa::absorb`]), plus the
//!    learner-domain demonstrations where they were recorded under the learner domain's physics.
//! 2. **Expert policy π_y**: behavioural cloning on the expert-domain demonstrations
//!    ([`crate::bc`]). These envs define one task each, so the alignment task and the target
//!    task coincide: the same π_y serves the alignment and the adaptation.
//! 3. **Dynamics model** `P̂_x(z, a) = z + μ + σ ⊙ net(z, a)` (3×64), least squares on
//!    learner-domain transitions, trained first and then frozen.
//! 4. **Alignment (GAMA)**: a state map φ: z_x → z_y and an action map ψ: a_y → a_x (2×64
//!    each) against a discriminator D on expert-domain transitions `(z_y, π_y(z_y), z'_y)`
//!    (2×64). A learner row `z_x` becomes the fake transition
//!    `(φ(z_x), u, φ(P̂_x(z_x, ψ(u))))` with `u = π_y(φ(z_x))`. D minimises the logistic loss
//!    (real 1, fake 0); φ and ψ minimise `−log D(fake)` plus `reconstruction_weight` times ψ's
//!    action reconstruction of the learner-domain alignment action (squared error in [−1, 1]
//!    units, or cross-entropy for discrete actions). Gradients run by hand through D, φ, P̂_x,
//!    ψ, π_y and φ again (reverse mode of each [`Mlp`]; π_y and P̂_x stay frozen).
//! 5. **Adaptation (zero-shot)**: deploy `a_x = ψ(π_y(φ(z_x)))` — argmax for discrete learner
//!    actions, `mid + half·tanh` onto the action box for continuous ones (`dail_common::adapted_policy`, where actors
//!    evaluate it).
//!
//! Actions as vectors: a discrete expert action enters ψ and D as π_y's softmax probabilities
//! (also on the real side, so D cannot tell the sides apart by one-hot rows); a discrete learner
//! action enters P̂_x as a one-hot row (data) or ψ's softmax (fake); a continuous learner action
//! is rescaled to [−1, 1].

use dail_common::adapted_policy::{self, AdaptedModel, AdaptedPolicy, SavedAction, SavedNet};
use dail_common::config::{BcConfig, PolicyConfig};
use dail_common::gama_pa_config::GamaPaConfig;
use dail_common::logits::{sigmoid, softmax_backward, softmax_in_place, softplus};
use dail_common::nn::{Activation, Adam, Mlp, NnError};
use dail_common::normalizer::RunningMeanStd;
use dail_common::policy::{ActionHead, Policy};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::algo::DemoRows;
use crate::dail_gan::{ActionKind, DomainDims};
use crate::error::LearnerError;
use crate::rollout::Batch;

/// Hidden activation of φ, ψ, D and the dynamics model (not given by the original paper).
pub const HIDDEN: Activation = Activation::Tanh;

/// Name of the deployable model in a run directory.
pub const MODEL_FILE: &str = "gama_pa.json";

/// Everything the adapted policy `ψ ∘ π_y ∘ φ` needs, as `gama_pa.json` stores it, plus what the
/// training measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GamaPaModel {
    /// The deployable policy (its fields stand at the top level of `gama_pa.json`).
    #[serde(flatten)]
    pub adapted: AdaptedModel,
    /// What the training measured.
    pub stats: GamaPaStats,
}

/// What [`GamaPa::fit`] measured.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GamaPaStats {
    /// Rows of expert-domain demonstrations (π_y's BC data).
    pub expert_rows: usize,
    /// Learner-domain alignment rows (ψ's reconstruction targets).
    pub learner_rows: usize,
    /// Learner-domain transitions of the dynamics model.
    pub dynamics_rows: usize,
    /// π_y's mean log-likelihood of the demo actions after BC.
    pub bc_log_likelihood: f64,
    /// Dynamics-model loss (standardised deltas, mean square) on the first minibatch and,
    /// averaged, over the last tenth of its steps.
    pub dynamics_loss_first: f64,
    /// See `dynamics_loss_first`.
    pub dynamics_loss_last: f64,
    /// Averages over the last tenth of the alignment iterations: D's loss, …
    pub d_loss: f64,
    /// … D's mean output on expert transitions, …
    pub d_real: f64,
    /// … on mapped learner transitions, …
    pub d_fake: f64,
    /// … φ/ψ's adversarial loss `−log D(fake)`, …
    pub adversarial_loss: f64,
    /// … and ψ's reconstruction loss.
    pub reconstruction_loss: f64,
    /// Reconstruction loss of the untrained maps (first iteration).
    pub reconstruction_loss_first: f64,
    /// Seconds the whole fit took.
    pub fit_seconds: f64,
}

impl GamaPaModel {
    /// Builds the adapted policy.
    pub fn policy(&self) -> Result<AdaptedPolicy, NnError> {
        self.adapted.policy()
    }
}

/// `(mid, half)` of dimension `j` of a bounded continuous action space.
fn mid_half(kind: &ActionKind, j: usize) -> Option<(f32, f32)> {
    match kind {
        ActionKind::Continuous { low, high, .. } => adapted_policy::mid_half(low, high, j),
        ActionKind::Discrete(_) => None,
    }
}

/// Learner-domain actions as rows of the dynamics model's action input: one-hot, or rescaled
/// to [−1, 1].
fn encode_learner_actions(kind: &ActionKind, raw: &[f32], rows: usize) -> Vec<f32> {
    let w = kind.encoded_width();
    let mut out = vec![0.0; rows * w];
    for i in 0..rows {
        match kind {
            ActionKind::Discrete(n) => {
                let a = (raw[i] as usize).min(n - 1);
                out[i * w + a] = 1.0;
            }
            ActionKind::Continuous { dim, .. } => {
                for j in 0..*dim {
                    let v = raw[i * dim + j];
                    out[i * w + j] =
                        mid_half(kind, j).map_or(v, |(m, h)| ((v - m) / h).clamp(-1.0, 1.0));
                }
            }
        }
    }
    out
}

/// π_y's output as the expert action vector: softmax probabilities or the Gaussian mean.
fn expert_action_vector(head: &ActionHead, mut out: Vec<f32>) -> Vec<f32> {
    if let ActionHead::Categorical { n } = head {
        out.chunks_mut(*n).for_each(softmax_in_place);
    }
    out
}

/// Rows `idx` of a row-major matrix of width `w`.
fn gather(data: &[f32], w: usize, idx: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(idx.len() * w);
    for &i in idx {
        out.extend_from_slice(&data[i * w..(i + 1) * w]);
    }
    out
}

/// Row-wise concatenation of matrices with widths `ws`.
fn concat(parts: &[(&[f32], usize)], rows: usize) -> Vec<f32> {
    let total: usize = parts.iter().map(|p| p.1).sum();
    let mut out = Vec::with_capacity(rows * total);
    for i in 0..rows {
        for (m, w) in parts {
            out.extend_from_slice(&m[i * w..(i + 1) * w]);
        }
    }
    out
}

/// Columns `from..from + w` of a row-major matrix of width `total`.
fn columns(m: &[f32], total: usize, from: usize, w: usize) -> Vec<f32> {
    m.chunks(total)
        .flat_map(|r| r[from..from + w].iter().copied())
        .collect()
}

fn add_into(a: &mut [f32], b: &[f32]) {
    a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
}

/// An [`Mlp`] with its Adam state.
struct Trained {
    net: Mlp,
    params: Vec<f32>,
    opt: Adam,
}

impl Trained {
    fn new(sizes: &[usize], lr: f32, rng: &mut impl Rng) -> Self {
        let net = Mlp::new(sizes, HIDDEN, 1.0, rng);
        let params = net.params();
        let opt = Adam::new(params.len(), lr);
        Self { net, params, opt }
    }

    fn step(&mut self, grads: &[f32]) {
        self.opt.step(&mut self.params, grads);
        self.net.set_params(&self.params).expect("same shape");
    }
}

/// The intermediate values of one fake transition batch.
struct Chain {
    /// φ(z_x).
    h: Vec<f32>,
    /// Expert action vector u = π_y(φ(z_x)).
    u: Vec<f32>,
    /// ψ(u) as the dynamics model's action input (softmax or tanh).
    v: Vec<f32>,
    /// The dynamics model's input `[z_x, v]`.
    dyn_in: Vec<f32>,
    /// Predicted next state z'_x.
    z_next: Vec<f32>,
    /// D's input `[φ(z_x), u, φ(z'_x)]`.
    x: Vec<f32>,
}

/// φ, ψ, D, the dynamics model and the frozen π_y, with the dimensions that join them.
struct Nets {
    phi: Trained,
    psi: Trained,
    d: Trained,
    dynamics: Trained,
    pi: Policy,
    learner: ActionKind,
    /// Mean and std of the standardised deltas of the dynamics model.
    delta_mean: Vec<f32>,
    delta_std: Vec<f32>,
    dx: usize,
    dy: usize,
    /// Expert action vector width.
    ay: usize,
    /// Learner action vector width.
    ax: usize,
}

impl Nets {
    fn new(
        cfg: &GamaPaConfig,
        pi: Policy,
        learner: ActionKind,
        dx: usize,
        rng: &mut impl Rng,
    ) -> Self {
        let dy = pi.obs_dim();
        let ay = pi.head.out_dim();
        let ax = learner.encoded_width();
        let sizes = |i: usize, h: &[usize], o: usize| {
            let mut s = vec![i];
            s.extend_from_slice(h);
            s.push(o);
            s
        };
        Self {
            phi: Trained::new(&sizes(dx, &cfg.state_map_hidden, dy), cfg.map_lr, rng),
            psi: Trained::new(&sizes(ay, &cfg.action_map_hidden, ax), cfg.map_lr, rng),
            d: Trained::new(
                &sizes(2 * dy + ay, &cfg.discriminator_hidden, 1),
                cfg.d_lr,
                rng,
            ),
            dynamics: Trained::new(
                &sizes(dx + ax, &cfg.dynamics_hidden, dx),
                cfg.dynamics_lr,
                rng,
            ),
            pi,
            learner,
            delta_mean: vec![0.0; dx],
            delta_std: vec![1.0; dx],
            dx,
            dy,
            ay,
            ax,
        }
    }

    /// One least-squares step of the dynamics model on `(z, a, z')` rows (`a` encoded);
    /// returns the loss before the step.
    fn dynamics_step(&mut self, z: &[f32], a: &[f32], z_next: &[f32], b: usize) -> f64 {
        let input = concat(&[(z, self.dx), (a, self.ax)], b);
        let pred = self.dynamics.net.forward(&input, b);
        let n = (b * self.dx) as f32;
        let mut loss = 0.0f64;
        let mut g = vec![0.0; b * self.dx];
        for k in 0..b * self.dx {
            let j = k % self.dx;
            let target = (z_next[k] - z[k] - self.delta_mean[j]) / self.delta_std[j];
            let e = pred[k] - target;
            loss += f64::from(e * e);
            g[k] = 2.0 * e / n;
        }
        let v = self.dynamics.net.vjp(&input, b, &g);
        self.dynamics.step(&v.grad_params);
        loss / f64::from(n)
    }

    /// Expert transitions `(z, π_y(z), z')` as D's input.
    fn real(&self, z: &[f32], z_next: &[f32], b: usize) -> Vec<f32> {
        let u = expert_action_vector(&self.pi.head, self.pi.net.forward(z, b));
        concat(&[(z, self.dy), (&u, self.ay), (z_next, self.dy)], b)
    }

    /// The fake transitions of learner rows `z`.
    fn chain(&self, z: &[f32], b: usize) -> Chain {
        let h = self.phi.net.forward(z, b);
        let u = expert_action_vector(&self.pi.head, self.pi.net.forward(&h, b));
        let r = self.psi.net.forward(&u, b);
        let v = match self.learner {
            ActionKind::Discrete(n) => {
                let mut p = r.clone();
                p.chunks_mut(n).for_each(softmax_in_place);
                p
            }
            ActionKind::Continuous { .. } => r.iter().map(|x| x.tanh()).collect(),
        };
        let dyn_in = concat(&[(z, self.dx), (&v, self.ax)], b);
        let q = self.dynamics.net.forward(&dyn_in, b);
        let z_next: Vec<f32> = (0..b * self.dx)
            .map(|k| {
                let j = k % self.dx;
                z[k] + self.delta_mean[j] + self.delta_std[j] * q[k]
            })
            .collect();
        let h_next = self.phi.net.forward(&z_next, b);
        let x = concat(&[(&h, self.dy), (&u, self.ay), (&h_next, self.dy)], b);
        Chain {
            h,
            u,
            v,
            dyn_in,
            z_next,
            x,
        }
    }

    /// One logistic-loss step of D (real → 1, fake → 0); returns (loss, mean D(real), mean
    /// D(fake)) before the step.
    fn d_step(&mut self, real: &[f32], fake: &[f32], b: usize) -> (f64, f64, f64) {
        let lr = self.d.net.forward(real, b);
        let lf = self.d.net.forward(fake, b);
        let bf = b as f32;
        let gr: Vec<f32> = lr
            .iter()
            .map(|&l| -(1.0 - sigmoid(f64::from(l)) as f32) / bf)
            .collect();
        let gf: Vec<f32> = lf
            .iter()
            .map(|&l| sigmoid(f64::from(l)) as f32 / bf)
            .collect();
        let mut g = self.d.net.param_grad(real, b, &gr);
        add_into(&mut g, &self.d.net.param_grad(fake, b, &gf));
        self.d.step(&g);
        let mean = |v: &[f32], f: &dyn Fn(f64) -> f64| {
            v.iter().map(|&l| f(f64::from(l))).sum::<f64>() / b as f64
        };
        let loss = mean(&lr, &|l| softplus(-l)) + mean(&lf, &softplus);
        (loss, mean(&lr, &sigmoid), mean(&lf, &sigmoid))
    }

    /// φ/ψ's losses on learner rows `z` with alignment actions `a_raw` (discrete: indices;
    /// continuous: raw): (adversarial `−log D(fake)`, reconstruction), and the gradient of
    /// `adversarial + w · reconstruction` with respect to the fake chain's raw ψ output and
    /// D's input.
    fn map_losses(
        &self,
        c: &Chain,
        a_raw: &[f32],
        w: f32,
        b: usize,
    ) -> (f64, f64, Vec<f32>, Vec<f32>) {
        let logits = self.d.net.forward(&c.x, b);
        let bf = b as f32;
        let adv = logits.iter().map(|&l| softplus(-f64::from(l))).sum::<f64>() / b as f64;
        let g_logit: Vec<f32> = logits
            .iter()
            .map(|&l| -(1.0 - sigmoid(f64::from(l)) as f32) / bf)
            .collect();
        let mut rec = 0.0f64;
        let mut g_r = vec![0.0; b * self.ax];
        match &self.learner {
            ActionKind::Discrete(n) => {
                for i in 0..b {
                    let a = (a_raw[i] as usize).min(n - 1);
                    let p = &c.v[i * n..(i + 1) * n];
                    rec -= f64::from(p[a].max(1e-12).ln());
                    for k in 0..*n {
                        let onehot = if k == a { 1.0 } else { 0.0 };
                        g_r[i * n + k] = w * (p[k] - onehot) / bf;
                    }
                }
            }
            kind @ ActionKind::Continuous { dim, .. } => {
                let target = encode_learner_actions(kind, a_raw, b);
                for k in 0..b * dim {
                    let e = c.v[k] - target[k];
                    rec += f64::from(e * e);
                    g_r[k] = w * 2.0 * e / bf * (1.0 - c.v[k] * c.v[k]);
                }
            }
        }
        (adv, rec / b as f64, g_r, g_logit)
    }

    /// The gradients of `adversarial + w · reconstruction` with respect to φ's and ψ's
    /// parameters on learner rows `z` (alignment actions `a_raw`), and the two losses; `c` is
    /// [`Nets::chain`] of `z` under the current φ and ψ.
    fn map_gradients(
        &self,
        z: &[f32],
        c: &Chain,
        a_raw: &[f32],
        w: f32,
        b: usize,
    ) -> (Vec<f32>, Vec<f32>, f64, f64) {
        let (adv, rec, mut g_r, g_logit) = self.map_losses(c, a_raw, w, b);
        let (dy, ay, dx, ax) = (self.dy, self.ay, self.dx, self.ax);
        let g_x = self.d.net.vjp(&c.x, b, &g_logit).grad_input;
        let width = 2 * dy + ay;
        let g_h1 = columns(&g_x, width, 0, dy);
        let g_u1 = columns(&g_x, width, dy, ay);
        let g_h2 = columns(&g_x, width, dy + ay, dy);
        // φ(z'_x) → z'_x → the dynamics model's action input v → ψ's raw output r.
        let v_phi2 = self.phi.net.vjp(&c.z_next, b, &g_h2);
        let g_q: Vec<f32> = v_phi2
            .grad_input
            .iter()
            .enumerate()
            .map(|(k, g)| g * self.delta_std[k % dx])
            .collect();
        let g_dyn = self.dynamics.net.vjp(&c.dyn_in, b, &g_q).grad_input;
        let g_v = columns(&g_dyn, dx + ax, dx, ax);
        let g_v_r = match self.learner {
            ActionKind::Discrete(n) => softmax_backward(&c.v, &g_v, n, 1.0),
            ActionKind::Continuous { .. } => g_v
                .iter()
                .zip(&c.v)
                .map(|(g, v)| g * (1.0 - v * v))
                .collect(),
        };
        add_into(&mut g_r, &g_v_r);
        // ψ(u) → u → π_y's output → φ(z_x).
        let v_psi = self.psi.net.vjp(&c.u, b, &g_r);
        let mut g_u = g_u1;
        add_into(&mut g_u, &v_psi.grad_input);
        let g_o = match self.pi.head {
            ActionHead::Categorical { n } => softmax_backward(&c.u, &g_u, n, 1.0),
            ActionHead::Gaussian { .. } => g_u,
        };
        let mut g_h = g_h1;
        add_into(&mut g_h, &self.pi.net.vjp(&c.h, b, &g_o).grad_input);
        let mut g_phi = self.phi.net.param_grad(z, b, &g_h);
        add_into(&mut g_phi, &v_phi2.grad_params);
        (g_phi, v_psi.grad_params, adv, rec)
    }

    /// One step of φ and ψ on learner rows `z` (alignment actions `a_raw`, `c` their
    /// [`Nets::chain`]); returns the (adversarial, reconstruction) losses before the step.
    fn map_step(&mut self, z: &[f32], c: &Chain, a_raw: &[f32], w: f32, b: usize) -> (f64, f64) {
        let (g_phi, g_psi, adv, rec) = self.map_gradients(z, c, a_raw, w, b);
        self.phi.step(&g_phi);
        self.psi.step(&g_psi);
        (adv, rec)
    }
}

/// Learner-domain rows `(obs, action, next obs)`, raw, row-major.
#[derive(Debug, Clone, Default)]
struct Transitions {
    obs: Vec<f32>,
    actions: Vec<f32>,
    next_obs: Vec<f32>,
}

/// Within-episode transitions `(t, t + 1)` of a demonstration set: the row indices `t`.
fn demo_pairs(rows: &DemoRows) -> Vec<usize> {
    let d = &rows.demos;
    let mut out = vec![];
    for e in 0..d.episodes() {
        let (start, len) = d.episode(e);
        out.extend(start..start + len.saturating_sub(1));
    }
    out
}

/// What GAMA-PA learns from, besides the exploration rows.
pub struct GamaPaInputs {
    /// `[gama_pa]`.
    pub cfg: GamaPaConfig,
    /// π_y's behavioural cloning.
    pub bc: BcConfig,
    /// π_y's network and the observation normalisation.
    pub policy: PolicyConfig,
    /// Expert-domain demonstrations.
    pub expert: DemoRows,
    /// The expert domain's shape.
    pub expert_dims: DomainDims,
    /// Learner-domain alignment demonstrations.
    pub learner: DemoRows,
    /// The learner domain's shape.
    pub learner_dims: DomainDims,
    /// Whether `learner` was recorded under the learner domain's physics (then the dynamics
    /// model learns from it too).
    pub learner_demos_in_domain: bool,
}

/// GAMA-PA's state in the learner process: the data, then (after [`GamaPa::fit`]) the
/// adapted policy.
pub struct GamaPa {
    inputs: GamaPaInputs,
    explored: Transitions,
    model: Option<GamaPaModel>,
}

impl GamaPa {
    /// GAMA-PA on `inputs`, with no exploration rows yet.
    pub fn new(inputs: GamaPaInputs) -> Self {
        Self {
            inputs,
            explored: Transitions::default(),
            model: None,
        }
    }

    /// Keeps a batch of exploration rows for the dynamics model.
    pub fn absorb(&mut self, b: &Batch) {
        self.explored.obs.extend_from_slice(&b.obs);
        self.explored.actions.extend_from_slice(&b.actions);
        self.explored.next_obs.extend_from_slice(&b.next_obs);
    }

    /// Exploration rows kept so far.
    pub fn explored_rows(&self) -> usize {
        self.explored.obs.len() / self.inputs.learner_dims.obs_dim
    }

    /// The adapted policy's model, once [`GamaPa::fit`] ran.
    pub fn model(&self) -> Option<&GamaPaModel> {
        self.model.as_ref()
    }

    /// Steps 2–5 of the module docs: BC of π_y, the dynamics model, the alignment; keeps the
    /// adapted policy's model.
    pub fn fit(&mut self, rng: &mut impl Rng) -> Result<&GamaPaModel, LearnerError> {
        let t0 = std::time::Instant::now();
        let inp = &self.inputs;
        let cfg = inp.cfg.clone();
        let (dx, dy) = (inp.learner_dims.obs_dim, inp.expert_dims.obs_dim);
        let xa = inp.learner_dims.action.raw_width();
        let b = cfg.batch;

        // 2. π_y by behavioural cloning on the expert-domain demonstrations.
        let e = &inp.expert.demos;
        let head = match &inp.expert_dims.action {
            ActionKind::Discrete(n) => ActionHead::Categorical { n: *n },
            ActionKind::Continuous { dim, .. } => ActionHead::Gaussian { dim: *dim },
        };
        let mut pi = Policy::new(
            dy,
            head.clone(),
            &inp.policy.hidden,
            inp.policy.activation,
            inp.policy.log_std_init,
            rng,
        );
        let bc = crate::bc::train(
            &mut pi,
            &e.observations,
            &e.actions,
            e.rows(),
            &inp.bc,
            &inp.policy,
            rng,
        );
        let ze = bc.norm.apply_strided(&e.observations, dy, 0, e.rows());
        let expert_pairs = demo_pairs(&inp.expert);

        // 3. The learner-domain dynamics model.
        let l = &inp.learner.demos;
        let mut dyn_data = self.explored.clone();
        if inp.learner_demos_in_domain {
            for t in demo_pairs(&inp.learner) {
                dyn_data
                    .obs
                    .extend_from_slice(&l.observations[t * dx..(t + 1) * dx]);
                dyn_data
                    .actions
                    .extend_from_slice(&l.actions[t * xa..(t + 1) * xa]);
                dyn_data
                    .next_obs
                    .extend_from_slice(&l.observations[(t + 1) * dx..(t + 2) * dx]);
            }
        }
        let n_dyn = dyn_data.obs.len() / dx;
        if n_dyn == 0 || expert_pairs.is_empty() || l.rows() == 0 {
            return Err(LearnerError::GamaPaData {
                dynamics: n_dyn,
                expert: expert_pairs.len(),
                alignment: l.rows(),
            });
        }
        let mut rms = RunningMeanStd::new(dx);
        rms.update_strided(&dyn_data.obs, dx, n_dyn);
        rms.update_strided(&l.observations, dx, l.rows());
        let norm_x = rms.snapshot(inp.policy.obs_clip, inp.policy.normalize_obs);
        let zd = norm_x.apply_strided(&dyn_data.obs, dx, 0, n_dyn);
        let zd_next = norm_x.apply_strided(&dyn_data.next_obs, dx, 0, n_dyn);
        let ad = encode_learner_actions(&inp.learner_dims.action, &dyn_data.actions, n_dyn);
        let mut nets = Nets::new(&cfg, pi, inp.learner_dims.action.clone(), dx, rng);
        let mut delta = RunningMeanStd::new(dx);
        let deltas: Vec<f32> = zd_next.iter().zip(&zd).map(|(a, b)| a - b).collect();
        delta.update_strided(&deltas, dx, n_dyn);
        nets.delta_mean = delta.mean.iter().map(|&m| m as f32).collect();
        nets.delta_std = delta
            .var
            .iter()
            .map(|&v| (v.sqrt() as f32).max(1e-3))
            .collect();
        let draw = |rng: &mut dyn rand::RngCore, n: usize| -> Vec<usize> {
            (0..b).map(|_| rng.gen_range(0..n)).collect()
        };
        let (mut dyn_first, mut dyn_tail, mut tail_n) = (f64::NAN, 0.0, 0usize);
        let tail_from = cfg.dynamics_steps - cfg.dynamics_steps / 10;
        for s in 0..cfg.dynamics_steps {
            let idx = draw(rng, n_dyn);
            let loss = nets.dynamics_step(
                &gather(&zd, dx, &idx),
                &gather(&ad, nets.ax, &idx),
                &gather(&zd_next, dx, &idx),
                b,
            );
            if s == 0 {
                dyn_first = loss;
            }
            if s >= tail_from {
                dyn_tail += loss;
                tail_n += 1;
            }
        }

        // 4. The alignment: D against φ and ψ.
        let zl = norm_x.apply_strided(&l.observations, dx, 0, l.rows());
        let mut sums = [0.0f64; 5];
        let mut n_tail = 0usize;
        let mut rec_first = f64::NAN;
        let tail = cfg.iterations - cfg.iterations / 10;
        for it in 0..cfg.iterations {
            let ie: Vec<usize> = draw(rng, expert_pairs.len())
                .into_iter()
                .map(|k| expert_pairs[k])
                .collect();
            let ie_next: Vec<usize> = ie.iter().map(|i| i + 1).collect();
            let real = nets.real(&gather(&ze, dy, &ie), &gather(&ze, dy, &ie_next), b);
            let il = draw(rng, l.rows());
            let z = gather(&zl, dx, &il);
            let a = gather(&l.actions, xa, &il);
            // D's step leaves φ and ψ as they are, so the maps' step reuses the same chain.
            let fake = nets.chain(&z, b);
            let (ld, dr, df) = nets.d_step(&real, &fake.x, b);
            let (adv, rec) = nets.map_step(&z, &fake, &a, cfg.reconstruction_weight, b);
            if it == 0 {
                rec_first = rec;
            }
            if it >= tail {
                for (s, v) in sums.iter_mut().zip([ld, dr, df, adv, rec]) {
                    *s += v;
                }
                n_tail += 1;
            }
        }
        let avg = |s: f64, n: usize| if n == 0 { f64::NAN } else { s / n as f64 };
        let stats = GamaPaStats {
            expert_rows: e.rows(),
            learner_rows: l.rows(),
            dynamics_rows: n_dyn,
            bc_log_likelihood: bc.log_likelihood.last().copied().unwrap_or(f64::NAN),
            dynamics_loss_first: dyn_first,
            dynamics_loss_last: avg(dyn_tail, tail_n),
            d_loss: avg(sums[0], n_tail),
            d_real: avg(sums[1], n_tail),
            d_fake: avg(sums[2], n_tail),
            adversarial_loss: avg(sums[3], n_tail),
            reconstruction_loss: avg(sums[4], n_tail),
            reconstruction_loss_first: rec_first,
            fit_seconds: t0.elapsed().as_secs_f64(),
        };

        // 5. The adapted policy ψ ∘ π_y ∘ φ.
        self.model = Some(GamaPaModel {
            adapted: AdaptedModel {
                learner_norm: norm_x,
                state_map: SavedNet::of(&nets.phi.net),
                expert_policy: SavedNet::of(&nets.pi.net),
                expert_head: head,
                action_map: SavedNet::of(&nets.psi.net),
                learner_action: match &inp.learner_dims.action {
                    ActionKind::Discrete(n) => SavedAction::Discrete(*n),
                    ActionKind::Continuous { low, high, .. } => SavedAction::Continuous {
                        low: low.clone(),
                        high: high.clone(),
                    },
                },
            },
            stats,
        });
        Ok(self.model.as_ref().expect("just set"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    fn rows(rng: &mut StdRng, n: usize, w: usize) -> Vec<f32> {
        (0..n * w).map(|_| rng.gen_range(-1.0..1.0)).collect()
    }

    fn nets(learner: ActionKind, expert: ActionHead, rng: &mut StdRng) -> Nets {
        let cfg = GamaPaConfig {
            map_lr: 1e-3,
            ..GamaPaConfig::default()
        };
        let pi = Policy::new(3, expert, &[16], Activation::Tanh, 0.0, rng);
        Nets::new(&cfg, pi, learner, 4, rng)
    }

    fn continuous() -> ActionKind {
        ActionKind::Continuous {
            dim: 1,
            low: vec![-2.0],
            high: vec![2.0],
        }
    }

    #[test]
    fn a_dynamics_step_lowers_its_loss_on_fixed_rows() {
        let mut rng = StdRng::seed_from_u64(1);
        let mut n = nets(
            ActionKind::Discrete(2),
            ActionHead::Gaussian { dim: 1 },
            &mut rng,
        );
        let b = 64;
        let z = rows(&mut rng, b, 4);
        let a = encode_learner_actions(&ActionKind::Discrete(2), &vec![1.0; b], b);
        let z_next: Vec<f32> = z.iter().map(|v| 0.9 * v + 0.1).collect();
        let first = n.dynamics_step(&z, &a, &z_next, b);
        for _ in 0..50 {
            n.dynamics_step(&z, &a, &z_next, b);
        }
        let after = n.dynamics_step(&z, &a, &z_next, b);
        assert!(after < 0.5 * first, "{first} -> {after}");
    }

    #[test]
    fn a_discriminator_step_lowers_its_loss_on_fixed_transitions() {
        let mut rng = StdRng::seed_from_u64(2);
        let mut n = nets(continuous(), ActionHead::Categorical { n: 3 }, &mut rng);
        let b = 64;
        let real = n.real(&rows(&mut rng, b, 3), &rows(&mut rng, b, 3), b);
        let fake = n.chain(&rows(&mut rng, b, 4), b).x;
        let (first, ..) = n.d_step(&real, &fake, b);
        let (second, ..) = n.d_step(&real, &fake, b);
        for _ in 0..30 {
            n.d_step(&real, &fake, b);
        }
        let (after, dr, df) = n.d_step(&real, &fake, b);
        assert!(second < first && after < second, "{first} {second} {after}");
        assert!(
            dr > df,
            "D(real) {dr} must exceed D(fake) {df} after training"
        );
    }

    /// The map step's hand-written gradient lowers the combined loss, for each action kind.
    #[test]
    fn a_map_step_lowers_the_adversarial_plus_reconstruction_loss() {
        for (learner, expert) in [
            (ActionKind::Discrete(2), ActionHead::Gaussian { dim: 1 }),
            (continuous(), ActionHead::Categorical { n: 3 }),
        ] {
            let mut rng = StdRng::seed_from_u64(3);
            let mut n = nets(learner.clone(), expert, &mut rng);
            let b = 64;
            let z = rows(&mut rng, b, 4);
            let a: Vec<f32> = match learner {
                ActionKind::Discrete(_) => (0..b).map(|i| (z[i * 4] > 0.0) as u8 as f32).collect(),
                _ => (0..b).map(|i| 2.0 * z[i * 4]).collect(),
            };
            let loss = |n: &Nets| {
                let c = n.chain(&z, b);
                let (adv, rec, ..) = n.map_losses(&c, &a, 1.0, b);
                adv + rec
            };
            let first = loss(&n);
            for _ in 0..20 {
                let c = n.chain(&z, b);
                n.map_step(&z, &c, &a, 1.0, b);
            }
            let after = loss(&n);
            assert!(after < first, "{learner:?}: {first} -> {after}");
        }
    }

    /// Finite differences confirm the hand-written gradient along the longest path (D, φ, the
    /// dynamics model, ψ, π_y and φ again), for φ's and for ψ's parameters, with both
    /// reconstruction forms.
    #[test]
    fn the_map_gradients_match_finite_differences() {
        for (learner, expert) in [
            (ActionKind::Discrete(2), ActionHead::Categorical { n: 3 }),
            (continuous(), ActionHead::Gaussian { dim: 1 }),
        ] {
            let mut rng = StdRng::seed_from_u64(4);
            let mut n = nets(learner, expert, &mut rng);
            n.delta_std = vec![0.5; 4];
            let b = 8;
            let z = rows(&mut rng, b, 4);
            let a: Vec<f32> = (0..b)
                .map(|i| f32::from(u8::from(z[i * 4] > 0.0)))
                .collect();
            let loss = |n: &Nets| {
                let c = n.chain(&z, b);
                let (adv, rec, ..) = n.map_losses(&c, &a, 0.7, b);
                adv + 0.7 * rec
            };
            let c = n.chain(&z, b);
            let (g_phi, g_psi, ..) = n.map_gradients(&z, &c, &a, 0.7, b);
            for which in 0..2 {
                let (base, grad) = match which {
                    0 => (n.phi.params.clone(), &g_phi),
                    _ => (n.psi.params.clone(), &g_psi),
                };
                let dir: Vec<f32> = (0..base.len()).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let eps = 1e-2f32;
                let mut at = |sign: f32| {
                    let p: Vec<f32> = base
                        .iter()
                        .zip(&dir)
                        .map(|(p, d)| p + sign * eps * d)
                        .collect();
                    let net = if which == 0 {
                        &mut n.phi.net
                    } else {
                        &mut n.psi.net
                    };
                    net.set_params(&p).unwrap();
                    loss(&n)
                };
                let numeric = (at(1.0) - at(-1.0)) / (2.0 * f64::from(eps));
                let net = if which == 0 {
                    &mut n.phi.net
                } else {
                    &mut n.psi.net
                };
                net.set_params(&base).unwrap();
                let analytic: f64 = grad.iter().zip(&dir).map(|(g, d)| f64::from(g * d)).sum();
                assert!(
                    (numeric - analytic).abs() <= 2e-2 * numeric.abs().max(analytic.abs()) + 1e-3,
                    "net {which}: numeric {numeric} vs analytic {analytic}"
                );
            }
        }
    }

    #[test]
    fn the_adapted_policy_survives_a_save_and_load() {
        let mut rng = StdRng::seed_from_u64(5);
        let n = nets(continuous(), ActionHead::Gaussian { dim: 1 }, &mut rng);
        let model = GamaPaModel {
            adapted: AdaptedModel {
                learner_norm: RunningMeanStd::new(4).snapshot(10.0, true),
                state_map: SavedNet::of(&n.phi.net),
                expert_policy: SavedNet::of(&n.pi.net),
                expert_head: n.pi.head.clone(),
                action_map: SavedNet::of(&n.psi.net),
                learner_action: SavedAction::Continuous {
                    low: vec![-2.0],
                    high: vec![2.0],
                },
            },
            stats: GamaPaStats::default(),
        };
        let text = serde_json::to_string(&model).unwrap();
        let back: GamaPaModel = serde_json::from_str(&text).unwrap();
        let (p, q) = (model.policy().unwrap(), back.policy().unwrap());
        for _ in 0..10 {
            let obs = rows(&mut rng, 1, 4);
            let (mut x, mut y) = ([0.0f32], [0.0f32]);
            p.act(&obs, &mut x);
            q.act(&obs, &mut y);
            assert_eq!(x, y);
            assert!((-2.0..=2.0).contains(&x[0]), "{x:?} outside the action box");
        }
    }
}
