//! GWIL (`--algo gwil`, issue 17): Gromov–Wasserstein imitation learning (Fickinger, Cohen,
//! Russell, Amos, *Cross-Domain Imitation Learning via Optimal Transport*, ICLR 2022), the whole
//! reward top to bottom. Design notes with the reasons: `docs/gwil.md`.
//!
//! # The idea
//! An expert trajectory and a learner episode live in different spaces, but each has its own
//! geometry: the distances between its points. GWIL couples the two trajectories' points by
//! the Gromov–Wasserstein coupling `T` of their distance matrices (the coupling that keeps
//! pairs of points that are close in one trajectory close in the other), and pays each learner
//! step by how little it adds to the coupling's loss. A learner whose episode is shaped like
//! the expert's, whatever the spaces, is paid most.
//!
//! # One batch ([`Gwil::rewards`])
//! 1. **Episodes.** The batch's segments are grouped by env copy (actor, env) and ordered by
//!    fragment counter, then cut where an episode starts (`episode_step` 0) or ends
//!    (terminated or truncated). A piece whose episode began in an earlier batch is joined to
//!    the points kept from there (`carry`), so with fixed-length episodes that span batches
//!    every coupling still sees the episode from its start; a piece that goes on past the
//!    batch is coupled as far as it goes (its later steps are coupled again, whole, in the
//!    next batch). With the dm_control defaults (1000-step batches per env copy, episodes
//!    aligned with them) every piece is one whole episode.
//! 2. **Points.** Step `t` of an episode is a point when `t % stride == 0`: the observation,
//!    followed (`include_actions`) by the action — clipped to the action bounds, or one-hot
//!    for a discrete action. The expert trajectory is episode `expert_episode` of the
//!    expert-domain demonstrations, made into points the same way.
//! 3. **Coupling.** Euclidean distance matrices of both point sets, each scaled to a maximum
//!    of 1; uniform weights; `T` by [`crate::gromov::entropic_gromov_wasserstein`] (ε
//!    `epsilon`) or [`crate::gromov::gromov_wasserstein`] (`solver`), exactly as the reference
//!    code calls POT. The pieces of a batch are coupled in parallel (rayon).
//! 4. **Reward.** Point `j` earns `r_j = −Σ_i (L ⊗ T)_ij T_ij`
//!    ([`crate::gromov::gw_column_losses`]): its share of the GW loss. Every learner step gets
//!    the reward of the point at or before it, times `points / steps`, so an episode's rewards
//!    sum to minus its coupling's loss at any stride.
//! 5. **Standardisation** (`standardize`): none, over the run so far, or over the batch.
//!
//! # The isometry ambiguity
//! The GW loss depends on each trajectory only through its distance matrix. Any isometry of
//! a trajectory's points (a mirror image, a rotation) and any reordering of them in time (a
//! swing-down for a swing-up, with `include_actions = false`) leaves the loss, and so every
//! reward, unchanged. The tests below show it; `docs/gwil.md` reports what it did in the runs.

use std::collections::BTreeMap;
use std::time::Instant;

use dail_common::gwil_config::{GwSolver, GwStandardize, GwWeights, GwilConfig};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};

use crate::algo::DemoRows;
use crate::dail_gan::{ActionKind, DomainDims};
use crate::dense::Matrix;
use crate::error::LearnerError;
use crate::gromov::{
    entropic_gromov_wasserstein, fused_gromov_wasserstein, gromov_wasserstein, gw_column_losses,
    POT_EXACT_MAX_ITER, POT_EXACT_TOL,
};
use crate::rollout::Batch;

/// What `standardize = "all"` keeps across updates (saved in checkpoints): every reward's
/// count, mean and sum of squared deviations (Welford).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GwilState {
    /// Rewards seen.
    pub count: u64,
    /// Their mean.
    pub mean: f64,
    /// Their sum of squared deviations from the mean.
    pub m2: f64,
}

/// The points kept of an env copy's episode that goes on into the next batch.
#[derive(Debug, Clone)]
struct Carry {
    /// `episode_step` of the first row seen (0 unless the episode's start was missed).
    first_step: u32,
    /// Whether the episode's first step was seen.
    from_start: bool,
    /// `episode_step` of the last row seen.
    last_step: u32,
    /// The points so far.
    points: Vec<Vec<f64>>,
}

/// One episode's rows in this batch, and where its earlier points are.
struct Piece {
    /// The (actor, env) copy.
    key: (u32, u32),
    /// Batch rows, in step order.
    rows: Vec<usize>,
    /// Points of the same episode from earlier batches.
    prefix: Vec<Vec<f64>>,
    /// `episode_step` of the first known row (carried or in this batch).
    first_step: u32,
    /// Whether the episode's first step is known (in this batch or carried).
    from_start: bool,
    /// Whether the episode ends inside this batch.
    ended: bool,
}

/// The coupling of one piece.
struct Coupled {
    /// Per-row reward (raw, before standardisation), in the order of `Piece::rows`.
    rewards: Vec<f64>,
    /// The points of the whole episode so far (kept if it goes on).
    points: Vec<Vec<f64>>,
    /// GW loss of the coupling.
    loss: f64,
    /// Solver iterations.
    iterations: usize,
}

/// GWIL's expert trajectory, configuration and per-env episode state.
pub struct Gwil {
    cfg: GwilConfig,
    learner: DomainDims,
    /// The expert trajectory's distance matrix, scaled to a maximum of 1.
    expert_distances: Matrix,
    /// Its points' weights.
    expert_weights: Vec<f64>,
    /// Its points' coordinates shared with the learner domain, each times its
    /// `fused_expert_scale` factor (fused GW only).
    expert_shared: Vec<Vec<f64>>,
    /// Its number of points.
    expert_points: usize,
    carry: BTreeMap<(u32, u32), Carry>,
    state: GwilState,
}

impl Gwil {
    /// GWIL with the expert trajectory `[gwil] expert_episode` of `expert` (rows of an env of
    /// shape `expert_dims`), for learner rows of shape `learner_dims`.
    ///
    /// # Errors
    /// [`LearnerError::GwilExpert`] when the demonstrations have no such episode, or it has fewer
    /// than two points at the configured stride.
    pub fn new(
        cfg: GwilConfig,
        expert: &DemoRows,
        expert_dims: DomainDims,
        learner_dims: DomainDims,
    ) -> Result<Self, LearnerError> {
        let d = &expert.demos;
        if cfg.expert_episode >= d.episodes() {
            return Err(LearnerError::GwilExpert(format!(
                "`gwil.expert_episode` is {} but the expert-domain demonstrations have {} episodes",
                cfg.expert_episode,
                d.episodes()
            )));
        }
        let (start, len) = d.episode(cfg.expert_episode);
        let (od, ad) = (expert_dims.obs_dim, expert_dims.action.raw_width());
        let points: Vec<Vec<f64>> = (start..start + len)
            .filter(|&r| (expert.t[r] as usize).is_multiple_of(cfg.stride))
            .map(|r| {
                point(
                    &d.observations[r * od..(r + 1) * od],
                    &d.actions[r * ad..(r + 1) * ad],
                    &expert_dims,
                    cfg.include_actions,
                )
            })
            .collect();
        let lod = learner_dims.obs_dim;
        for (list, dim, which) in [
            (&cfg.fused_expert_coords, od, "fused_expert_coords"),
            (&cfg.fused_learner_coords, lod, "fused_learner_coords"),
        ] {
            if let Some(&bad) = list.iter().find(|&&k| k >= dim) {
                return Err(LearnerError::GwilExpert(format!(
                    "`gwil.{which}` names observation index {bad}, but that domain's \
                     observations have {dim} coordinates"
                )));
            }
        }
        if points.len() < 2 {
            return Err(LearnerError::GwilExpert(format!(
                "the expert trajectory (episode {} of the demonstrations, {len} steps) has {} \
                 point(s) at `gwil.stride` {}: at least 2 are needed",
                cfg.expert_episode,
                points.len(),
                cfg.stride
            )));
        }
        Ok(Self {
            expert_points: points.len(),
            expert_weights: weights(&points, cfg.weights),
            expert_shared: points
                .iter()
                .map(|x| shared_coords(x, &cfg.fused_expert_coords, &cfg.fused_expert_scale))
                .collect(),
            expert_distances: scaled_distances(&points),
            cfg,
            learner: learner_dims,
            carry: BTreeMap::new(),
            state: GwilState::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &GwilConfig {
        &self.cfg
    }

    /// Points of the expert trajectory.
    pub fn expert_points(&self) -> usize {
        self.expert_points
    }

    /// What a checkpoint keeps.
    pub fn state(&self) -> GwilState {
        self.state
    }

    /// Restores what [`Gwil::state`] returned.
    pub fn load_state(&mut self, s: GwilState) {
        self.state = s;
    }

    /// The per-row rewards of `batch` and GWIL's metrics (namespaced `gwil/`).
    pub fn rewards(&mut self, batch: &Batch) -> (Vec<f32>, Map<String, Value>) {
        let clock = Instant::now();
        let pieces = self.pieces(batch);
        let coupled: Vec<Coupled> = pieces.par_iter().map(|p| self.couple(batch, p)).collect();
        let mut raw = vec![0.0f64; batch.len()];
        let (mut losses, mut iterations) = (Vec::new(), 0usize);
        let mut carry = BTreeMap::new();
        for (p, c) in pieces.iter().zip(coupled) {
            for (&row, &r) in p.rows.iter().zip(&c.rewards) {
                raw[row] = r;
            }
            if p.ended && p.from_start {
                losses.push(c.loss);
            }
            iterations += c.iterations;
            if !p.ended {
                let last = *p.rows.last().expect("a piece has rows");
                carry.insert(
                    p.key,
                    Carry {
                        first_step: p.first_step,
                        from_start: p.from_start,
                        last_step: batch.episode_step[last],
                        points: c.points,
                    },
                );
            }
        }
        self.carry = carry;
        let raw_mean = raw.iter().sum::<f64>() / raw.len().max(1) as f64;
        let out = self.standardized(&raw);
        let mut m = Map::new();
        m.insert("gwil/pieces".into(), json!(pieces.len()));
        m.insert(
            "gwil/pieces_without_start".into(),
            json!(pieces.iter().filter(|p| !p.from_start).count()),
        );
        m.insert(
            "gwil/gw_loss".into(),
            json!(losses.iter().sum::<f64>() / losses.len().max(1) as f64),
        );
        m.insert(
            "gwil/solver_iterations".into(),
            json!(iterations as f64 / pieces.len().max(1) as f64),
        );
        m.insert("gwil/raw_reward_mean".into(), json!(raw_mean));
        m.insert("gwil/seconds".into(), json!(clock.elapsed().as_secs_f64()));
        (out, m)
    }

    /// The batch cut into episode pieces, joined to their carried points.
    fn pieces(&self, batch: &Batch) -> Vec<Piece> {
        let mut by_env: BTreeMap<(u32, u32), Vec<_>> = BTreeMap::new();
        for s in &batch.segments {
            by_env.entry((s.actor, s.env)).or_default().push(*s);
        }
        let mut pieces = Vec::new();
        for (key, mut segs) in by_env {
            segs.sort_by_key(|s| s.seq);
            let rows = segs.iter().flat_map(|s| s.start..s.start + s.len);
            let mut cur: Option<Piece> = None;
            for row in rows {
                let step = batch.episode_step[row];
                let continues = cur.as_ref().is_some_and(|p| {
                    let last = *p.rows.last().expect("a piece has rows");
                    batch.episode_step[last] + 1 == step
                });
                if !continues {
                    pieces.extend(cur.take());
                    let carried = self
                        .carry
                        .get(&key)
                        .filter(|_| pieces.iter().all(|p: &Piece| p.key != key))
                        .filter(|c| step > 0 && c.last_step + 1 == step);
                    cur = Some(Piece {
                        key,
                        rows: Vec::new(),
                        prefix: carried.map(|c| c.points.clone()).unwrap_or_default(),
                        first_step: carried.map_or(step, |c| c.first_step),
                        from_start: carried.map_or(step == 0, |c| c.from_start),
                        ended: false,
                    });
                }
                let p = cur.as_mut().expect("just made");
                p.rows.push(row);
                if batch.terminated[row] || batch.truncated[row] {
                    p.ended = true;
                    pieces.push(cur.take().expect("just made"));
                }
            }
            pieces.extend(cur);
        }
        pieces
    }

    /// Couples one piece (with its carried points) with the expert trajectory.
    fn couple(&self, batch: &Batch, p: &Piece) -> Coupled {
        let (od, ad) = (batch.obs_dim, batch.act_dim);
        let mut points = p.prefix.clone();
        // Row k of the piece belongs to point `owner[k]`.
        let mut owner = Vec::with_capacity(p.rows.len());
        for &row in &p.rows {
            if (batch.episode_step[row] as usize).is_multiple_of(self.cfg.stride)
                || points.is_empty()
            {
                points.push(point(
                    &batch.obs[row * od..(row + 1) * od],
                    &batch.actions[row * ad..(row + 1) * ad],
                    &self.learner,
                    self.cfg.include_actions,
                ));
            }
            owner.push(points.len() - 1);
        }
        if points.len() < 2 {
            // One point has no geometry: nothing to pay or punish.
            return Coupled {
                rewards: vec![0.0; p.rows.len()],
                points,
                loss: 0.0,
                iterations: 0,
            };
        }
        let m = points.len();
        let c2 = scaled_distances(&points);
        let (pw, qw) = (&self.expert_weights, &weights(&points, self.cfg.weights));
        let fused = (self.cfg.fused_alpha < 1.0).then(|| self.feature_cost(&points));
        let solved = match (self.cfg.solver, &fused) {
            (GwSolver::Exact, Some(fm)) => fused_gromov_wasserstein(
                fm,
                &self.expert_distances,
                &c2,
                pw,
                qw,
                self.cfg.fused_alpha,
                POT_EXACT_MAX_ITER,
                POT_EXACT_TOL,
                POT_EXACT_TOL,
            ),
            (GwSolver::Entropic, _) => entropic_gromov_wasserstein(
                &self.expert_distances,
                &c2,
                pw,
                qw,
                self.cfg.epsilon,
                self.cfg.max_iter,
                self.cfg.tol,
            ),
            (GwSolver::Exact, None) => gromov_wasserstein(
                &self.expert_distances,
                &c2,
                pw,
                qw,
                POT_EXACT_MAX_ITER,
                POT_EXACT_TOL,
                POT_EXACT_TOL,
            ),
        };
        let (cols, loss, iterations) = match solved.and_then(|s| {
            let mut cols = gw_column_losses(&self.expert_distances, &c2, pw, qw, &s.plan)?;
            if let Some(fm) = &fused {
                // The fused loss's share of column j: α·(GW share) + (1 − α)·Σ_i M_ij T_ij.
                let a = self.cfg.fused_alpha;
                for (j, c) in cols.iter_mut().enumerate() {
                    let lin: f64 = (0..fm.rows())
                        .map(|i| fm.get(i, j) * s.plan.get(i, j))
                        .sum();
                    *c = a * *c + (1.0 - a) * lin;
                }
            }
            Ok((cols, s.loss, s.iterations))
        }) {
            Ok(x) => x,
            Err(e) => {
                // Inputs are finite and the weights uniform, so only round-off gets here.
                tracing::warn!("gwil: no coupling for an episode ({e}); its reward is 0");
                (vec![0.0; m], 0.0, 0)
            }
        };
        // Steps known of the episode: the carried ones, then this piece's.
        let last = batch.episode_step[*p.rows.last().expect("a piece has rows")] as usize;
        let steps = last - p.first_step as usize + 1;
        let scale = m as f64 / steps as f64;
        Coupled {
            rewards: owner.iter().map(|&j| -cols[j] * scale).collect(),
            points,
            loss,
            iterations,
        }
    }

    /// Fused GW's feature cost: squared Euclidean distances between the expert's and the
    /// learner's shared coordinates (each times its scale factor), scaled to a maximum of 1
    /// (left as is when all are 0).
    fn feature_cost(&self, points: &[Vec<f64>]) -> Matrix {
        let shared: Vec<Vec<f64>> = points
            .iter()
            .map(|x| {
                shared_coords(
                    x,
                    &self.cfg.fused_learner_coords,
                    &self.cfg.fused_learner_scale,
                )
            })
            .collect();
        let mut m = Matrix::from_fn(self.expert_points, points.len(), |i, j| {
            self.expert_shared[i]
                .iter()
                .zip(&shared[j])
                .map(|(e, l)| (e - l) * (e - l))
                .sum::<f64>()
        });
        let max = m.as_slice().iter().copied().fold(0.0, f64::max);
        if max > 0.0 {
            m = m.map(|x| x / max);
        }
        m
    }

    /// `standardize` applied to the batch's raw rewards.
    fn standardized(&mut self, raw: &[f64]) -> Vec<f32> {
        let (mean, std) = match self.cfg.standardize {
            GwStandardize::None => return raw.iter().map(|&r| r as f32).collect(),
            GwStandardize::Batch => {
                let n = raw.len().max(1) as f64;
                let mean = raw.iter().sum::<f64>() / n;
                let var = raw.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
                (mean, var.sqrt())
            }
            GwStandardize::All => {
                let s = &mut self.state;
                for &r in raw {
                    s.count += 1;
                    let d = r - s.mean;
                    s.mean += d / s.count as f64;
                    s.m2 += d * (r - s.mean);
                }
                (s.mean, (s.m2 / s.count.max(1) as f64).sqrt())
            }
        };
        // numpy's std (ddof 0) and the reference's 1e-5.
        raw.iter()
            .map(|&r| ((r - mean) / (1e-5 + std)) as f32)
            .collect()
    }
}

/// A point's coordinates named by `coords`, each times its factor in `scale` (1 when `scale`
/// is empty): what fused GW compares across the domains.
fn shared_coords(point: &[f64], coords: &[usize], scale: &[f64]) -> Vec<f64> {
    coords
        .iter()
        .enumerate()
        .map(|(n, &k)| point[k] * scale.get(n).copied().unwrap_or(1.0))
        .collect()
}

/// A trajectory point: the observation, then (if `with_action`) the action — clipped to the
/// bounds where they are finite, one-hot where discrete.
fn point(obs: &[f32], action: &[f32], dims: &DomainDims, with_action: bool) -> Vec<f64> {
    let mut v: Vec<f64> = obs.iter().map(|&x| f64::from(x)).collect();
    if with_action {
        match &dims.action {
            ActionKind::Discrete(n) => {
                let a = action[0] as usize;
                v.extend((0..*n).map(|k| if k == a { 1.0 } else { 0.0 }));
            }
            ActionKind::Continuous { low, high, .. } => {
                v.extend(action.iter().enumerate().map(|(k, &a)| {
                    let (lo, hi) = (low[k], high[k]);
                    let a = if lo.is_finite() && hi.is_finite() {
                        a.clamp(lo, hi)
                    } else {
                        a
                    };
                    f64::from(a)
                }))
            }
        }
    }
    v
}

/// The weights of `points` (summing to 1): uniform, or each point's distance to the next
/// (the last point's to the one before), uniform again if the points never move.
fn weights(points: &[Vec<f64>], kind: GwWeights) -> Vec<f64> {
    let n = points.len();
    let uniform = vec![1.0 / n as f64; n];
    if kind == GwWeights::Uniform || n < 2 {
        return uniform;
    }
    let mut w: Vec<f64> = (0..n)
        .map(|i| {
            let j = if i + 1 < n { i + 1 } else { i - 1 };
            euclidean(&points[i], &points[j])
        })
        .collect();
    let total: f64 = w.iter().sum();
    if !(total > 0.0 && total.is_finite()) {
        return uniform;
    }
    w.iter_mut().for_each(|x| *x /= total);
    // POT checks the mass to 1e-9; renormalise once more so round-off cannot trip it.
    let again: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= again);
    w
}

/// The Euclidean distance of two points.
fn euclidean(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// The Euclidean distance matrix of `points` (scipy's `cdist`), divided by its maximum (left
/// as is when every distance is 0).
fn scaled_distances(points: &[Vec<f64>]) -> Matrix {
    let n = points.len();
    let mut d = Matrix::from_fn(n, n, |i, j| euclidean(&points[i], &points[j]));
    let max = d.as_slice().iter().copied().fold(0.0, f64::max);
    if max > 0.0 {
        d = d.map(|x| x / max);
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rollout::Segment;
    use dail_common::demos::{DemoMeta, Demos};

    fn dims(obs_dim: usize, act: usize) -> DomainDims {
        DomainDims {
            obs_dim,
            action: ActionKind::Continuous {
                dim: act,
                low: vec![-1.0; act],
                high: vec![1.0; act],
            },
        }
    }

    /// A pendulum-like trajectory: angle θ(t) swinging up from hanging, as (cos, sin, θ').
    fn swing(t: usize) -> [f32; 3] {
        let th = std::f32::consts::PI * (1.0 - (-(t as f32) / 15.0).exp());
        [th.cos(), th.sin(), 0.1 * (1.0 - th / std::f32::consts::PI)]
    }

    fn expert(len: usize) -> DemoRows {
        let mut obs = Vec::new();
        let mut act = Vec::new();
        for t in 0..len {
            obs.extend(swing(t));
            act.push((t as f32 / len as f32) - 0.5);
        }
        let demos = Demos {
            observations: obs,
            actions: act,
            rewards: vec![0.0; len],
            episode_starts: vec![0],
            episode_lengths: vec![len as i64],
            meta: DemoMeta {
                env_id: "x".into(),
                obs_dim: 3,
                act_dim: 1,
                discrete_actions: None,
                episodes: 1,
                seed: 0,
                expert_return_mean: 0.0,
                expert_return_std: 0.0,
                success_criterion: String::new(),
                source: String::new(),
                format_version: dail_common::demos::FORMAT_VERSION,
            },
        };
        DemoRows {
            t: (0..len as u32).collect(),
            demos,
        }
    }

    /// A batch of one env copy's `len` steps from `obs(t)` (episode steps from `first_step`;
    /// action `0.025·step − 0.5`, the 40-step expert's), cut into fragments of `frag` rows
    /// (segments in reverse order), the episode ending at `len` (truncated) if `ends`.
    fn batch(
        len: usize,
        frag: usize,
        first_step: u32,
        ends: bool,
        obs: impl Fn(usize) -> Vec<f32>,
    ) -> Batch {
        let od = obs(0).len();
        let mut b = Batch::new(od, 1);
        let mut segs = Vec::new();
        for (k, start) in (0..len).step_by(frag).enumerate() {
            segs.push(Segment {
                start,
                len: frag.min(len - start),
                actor: 3,
                env: 1,
                seq: k as u64,
            });
        }
        for t in 0..len {
            b.obs.extend(obs(t));
            b.next_obs.extend(obs(t + 1));
            b.actions
                .push(0.025 * (first_step as usize + t) as f32 - 0.5);
            b.actor_logp.push(0.0);
            b.env_rewards.push(0.0);
            b.episode_step.push(first_step + t as u32);
            b.terminated.push(false);
            b.truncated.push(ends && t + 1 == len);
        }
        segs.reverse();
        b.segments = segs;
        b
    }

    fn gwil(cfg: GwilConfig, len: usize) -> Gwil {
        Gwil::new(cfg, &expert(len), dims(3, 1), dims(3, 1)).unwrap()
    }

    fn raw() -> GwilConfig {
        GwilConfig {
            standardize: GwStandardize::None,
            solver: GwSolver::Exact,
            ..GwilConfig::default()
        }
    }

    /// The expert's own trajectory is the best a learner can do (GW loss 0); a trajectory that
    /// never moves and one that jitters at random are paid less.
    #[test]
    fn the_expert_shape_earns_the_most() {
        let len = 40;
        let mut g = gwil(raw(), len);
        let total =
            |g: &mut Gwil, b: &Batch| g.rewards(b).0.iter().map(|&r| f64::from(r)).sum::<f64>();
        let same = total(&mut g, &batch(len, 16, 0, true, |t| swing(t).to_vec()));
        let still = total(
            &mut g,
            &batch(len, 16, 0, true, |t| vec![1.0, 0.0, 0.001 * t as f32]),
        );
        let noise = total(
            &mut g,
            &batch(len, 16, 0, true, |t| {
                let x = (t as f32 * 12.9898).sin() * 43758.547;
                vec![x.fract(), (x * 1.7).fract(), (x * 3.1).fract()]
            }),
        );
        assert!(same.abs() < 1e-9, "{same}");
        assert!(same > still && same > noise, "{same} {still} {noise}");
        // The rewards of an episode sum to minus its coupling's loss.
        let (r, m) = g.rewards(&batch(len, 16, 0, true, |t| {
            vec![1.0, 0.0, 0.001 * t as f32]
        }));
        let sum: f64 = r.iter().map(|&x| f64::from(x)).sum();
        let loss = m["gwil/gw_loss"].as_f64().unwrap();
        assert!((sum + loss).abs() < 1e-5, "{sum} vs {loss}");
    }

    /// The isometry ambiguity, shown: a mirror image of the trajectory, and (states only) the
    /// same states in reverse time, earn exactly what the trajectory earns.
    #[test]
    fn mirrored_or_time_reversed_trajectories_earn_the_same() {
        let len = 30;
        let cfg = GwilConfig {
            include_actions: false,
            ..raw()
        };
        let mut g = gwil(cfg, len);
        let wobble = |t: usize| {
            let s = swing(t);
            vec![s[0], s[1] * 0.5, s[2] + 0.02 * (t as f32 * 0.7).sin()]
        };
        let (base, _) = g.rewards(&batch(len, len, 0, true, wobble));
        let (mirror, _) = g.rewards(&batch(len, len, 0, true, |t| {
            let v = wobble(t);
            vec![v[0], -v[1], -v[2]]
        }));
        let (reversed, _) = g.rewards(&batch(len, len, 0, true, |t| wobble(len - 1 - t)));
        let sum = |r: &[f32]| r.iter().map(|&x| f64::from(x)).sum::<f64>();
        assert!((sum(&base) - sum(&mirror)).abs() < 1e-6);
        assert!((sum(&base) - sum(&reversed)).abs() < 1e-6);
        for t in 0..len {
            assert!((base[t] - mirror[t]).abs() < 1e-6);
        }
    }

    /// An episode split over two batches is coupled from its start: the second batch's
    /// rewards equal those of the same steps coupled in one batch.
    #[test]
    fn an_episode_over_two_batches_is_coupled_from_its_start() {
        let len = 40;
        let obs = |t: usize| {
            let s = swing(t);
            vec![s[0], s[1], s[2] * 2.0]
        };
        let mut whole = gwil(raw(), len);
        let (all, _) = whole.rewards(&batch(len, 10, 0, true, obs));
        let mut split = gwil(raw(), len);
        let (first, m1) = split.rewards(&batch(20, 10, 0, false, obs));
        assert_eq!(first.len(), 20);
        assert_eq!(m1["gwil/pieces_without_start"], 0);
        let (second, m2) = split.rewards(&batch(20, 10, 20, true, |t| obs(t + 20)));
        assert_eq!(m2["gwil/pieces_without_start"], 0);
        for t in 0..20 {
            assert!(
                (second[t] - all[20 + t]).abs() < 1e-6,
                "step {}: {} vs {}",
                20 + t,
                second[t],
                all[20 + t]
            );
        }
        // A piece whose start was never seen is coupled as it is, and counted, also when it
        // goes on into the next batch; its rewards still sum to minus its coupling's loss.
        let mut fresh = gwil(raw(), len);
        let (_, m) = fresh.rewards(&batch(10, 10, 20, false, |t| obs(t + 20)));
        assert_eq!(m["gwil/pieces_without_start"], 1);
        let (r, m) = fresh.rewards(&batch(10, 10, 30, true, |t| obs(t + 30)));
        assert_eq!(m["gwil/pieces_without_start"], 1);
        assert_eq!(r.len(), 10);
    }

    /// Striding keeps an episode's total (minus the GW loss of its points) and gives every
    /// row between two points the earlier point's reward.
    #[test]
    fn a_stride_spreads_each_points_reward_over_its_steps() {
        let len = 40;
        let cfg = GwilConfig { stride: 4, ..raw() };
        let mut g = gwil(cfg, len);
        assert_eq!(g.expert_points(), 10);
        let (r, m) = g.rewards(&batch(len, 16, 0, true, |t| vec![1.0, 0.1 * t as f32, 0.0]));
        for t in 0..len {
            assert_eq!(r[t], r[t - t % 4], "step {t}");
        }
        let sum: f64 = r.iter().map(|&x| f64::from(x)).sum();
        assert!((sum + m["gwil/gw_loss"].as_f64().unwrap()).abs() < 1e-5);
    }

    /// Batch standardisation centres and scales the rewards; `all` carries its statistics.
    #[test]
    fn standardisation_centres_the_rewards() {
        let len = 40;
        let obs = |t: usize| vec![1.0, 0.05 * t as f32, (t as f32 * 0.3).sin()];
        for mode in [GwStandardize::Batch, GwStandardize::All] {
            let cfg = GwilConfig {
                standardize: mode,
                ..raw()
            };
            let mut g = gwil(cfg, len);
            let (r, _) = g.rewards(&batch(len, 16, 0, true, obs));
            let n = r.len() as f64;
            let mean = r.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
            let var = r
                .iter()
                .map(|&x| (f64::from(x) - mean).powi(2))
                .sum::<f64>()
                / n;
            assert!(mean.abs() < 1e-5, "{mode:?}: {mean}");
            // (r − mean) / (1e-5 + std), as the reference: below 1 by the 1e-5.
            assert!(var.sqrt() < 1.0 && var.sqrt() > 0.9, "{mode:?}: {var}");
        }
        let mut g = gwil(
            GwilConfig {
                standardize: GwStandardize::All,
                ..raw()
            },
            len,
        );
        g.rewards(&batch(len, 16, 0, true, obs));
        assert_eq!(g.state().count, len as u64);
    }

    /// Arc-length weights put the mass where the trajectory moves: a trajectory that rests
    /// after one swing gives its resting points almost none; one that never moves falls back
    /// to uniform weights.
    #[test]
    fn arc_length_weights_follow_motion() {
        let mut pts: Vec<Vec<f64>> = (0..10).map(|t| vec![f64::from(t), 0.0]).collect();
        pts.extend((0..30).map(|_| vec![9.0, 0.0]));
        let w = weights(&pts, GwWeights::ArcLength);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(
            w[..9].iter().all(|&x| (x - 1.0 / 9.0).abs() < 1e-12),
            "{w:?}"
        );
        assert!(w[10..].iter().all(|&x| x == 0.0), "{w:?}");
        let still = vec![vec![1.0, 2.0]; 5];
        assert_eq!(weights(&still, GwWeights::ArcLength), vec![0.2; 5]);
        assert_eq!(weights(&pts, GwWeights::Uniform), vec![1.0 / 40.0; 40]);
        // And GWIL runs with them: the expert's own shape still earns the most.
        let cfg = GwilConfig {
            weights: GwWeights::ArcLength,
            ..raw()
        };
        let mut g = gwil(cfg, 40);
        let total =
            |g: &mut Gwil, b: &Batch| g.rewards(b).0.iter().map(|&r| f64::from(r)).sum::<f64>();
        let same = total(&mut g, &batch(40, 16, 0, true, |t| swing(t).to_vec()));
        let other = total(
            &mut g,
            &batch(40, 16, 0, true, |t| {
                vec![1.0, 0.02 * t as f32, (t as f32 * 0.9).sin()]
            }),
        );
        assert!(same > other, "{same} vs {other}");
    }

    /// Fused GW: with the first two coordinates shared, a trajectory whose shared coordinates
    /// follow the expert's earns more than a mirror image of it, which plain GW cannot tell
    /// apart; the rewards still sum to minus the coupling's (fused) loss.
    #[test]
    fn a_shared_coordinate_breaks_the_mirror_ambiguity() {
        let len = 30;
        let base = GwilConfig {
            include_actions: false,
            ..raw()
        };
        let fused = GwilConfig {
            fused_alpha: 0.5,
            fused_expert_coords: vec![0, 1],
            fused_learner_coords: vec![0, 1],
            ..base.clone()
        };
        let same = |t: usize| swing(t).to_vec();
        let mirror = |t: usize| {
            let v = swing(t);
            vec![v[0], -v[1], -v[2]]
        };
        let total = |cfg: &GwilConfig, f: &dyn Fn(usize) -> Vec<f32>| {
            let mut g = gwil(cfg.clone(), len);
            let (r, m) = g.rewards(&batch(len, len, 0, true, f));
            let sum = r.iter().map(|&x| f64::from(x)).sum::<f64>();
            (sum, m["gwil/gw_loss"].as_f64().unwrap())
        };
        let (plain_same, _) = total(&base, &same);
        let (plain_mirror, _) = total(&base, &mirror);
        assert!((plain_same - plain_mirror).abs() < 1e-6);
        let (fused_same, loss) = total(&fused, &same);
        let (fused_mirror, _) = total(&fused, &mirror);
        assert!(
            fused_same > fused_mirror + 1e-3,
            "{fused_same} vs {fused_mirror}"
        );
        assert!((fused_same + loss).abs() < 1e-5, "{fused_same} vs {loss}");
        // A learner domain that measures the second coordinate with the other sign: a factor
        // of −1 makes the mirror image the match, and the same trajectory the mismatch.
        let flipped = GwilConfig {
            fused_learner_scale: vec![1.0, -1.0],
            ..fused.clone()
        };
        let (flipped_same, _) = total(&flipped, &same);
        let (flipped_mirror, _) = total(&flipped, &mirror);
        assert!((flipped_mirror - fused_same).abs() < 1e-6);
        assert!(
            flipped_mirror > flipped_same + 1e-3,
            "{flipped_mirror} vs {flipped_same}"
        );
        // A coordinate the learner domain does not have is refused.
        let bad = GwilConfig {
            fused_learner_coords: vec![0, 7],
            ..fused
        };
        assert!(Gwil::new(bad, &expert(len), dims(3, 1), dims(3, 1)).is_err());
    }

    #[test]
    fn a_missing_expert_episode_is_a_clear_error() {
        let cfg = GwilConfig {
            expert_episode: 3,
            ..raw()
        };
        let err = match Gwil::new(cfg, &expert(10), dims(3, 1), dims(3, 1)) {
            Ok(_) => panic!("accepted"),
            Err(e) => e.to_string(),
        };
        assert!(
            err.contains("expert_episode") && err.contains("1 episodes"),
            "{err}"
        );
    }
}
