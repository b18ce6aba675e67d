//! The on-policy batch: rows of accepted fragments gathered into dense matrices, read straight
//! from the shared-memory samples, plus the per-env segments that GAE runs over.

use dail_common::wire::{FragmentHeader, RowLayout};

/// One contiguous run of steps of one env copy (a fragment holds `n_envs` of them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Segment {
    /// First row in the batch.
    pub start: usize,
    /// Rows.
    pub len: usize,
    /// The sending actor ([`FragmentHeader::actor_id`]).
    pub actor: u32,
    /// The env copy within that actor's fragments.
    pub env: u32,
    /// The fragment's per-actor counter ([`FragmentHeader::seq`]): the segments of one
    /// (actor, env) in `seq` order are that env copy's consecutive steps.
    pub seq: u64,
}

/// Rows collected under one policy version.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Observation dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// Raw observations `s_t`, `len × obs_dim`.
    pub obs: Vec<f32>,
    /// Raw next observations `s_{t+1}` (final observation at episode ends), `len × obs_dim`.
    pub next_obs: Vec<f32>,
    /// Actions, `len × act_dim`.
    pub actions: Vec<f32>,
    /// log π(a|s) as computed by the actor.
    pub actor_logp: Vec<f32>,
    /// Environment rewards (used only by algorithms that train on the env reward).
    pub env_rewards: Vec<f32>,
    /// Step index of `s_t` within its episode.
    pub episode_step: Vec<u32>,
    /// Episode ended by the MDP.
    pub terminated: Vec<bool>,
    /// Episode cut by the time limit.
    pub truncated: Vec<bool>,
    /// Contiguous per-env runs.
    pub segments: Vec<Segment>,
    /// (return, length) of episodes that ended inside this batch.
    pub episodes: Vec<(f64, u32)>,
}

impl Batch {
    /// An empty batch for the given dimensions.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            ..Self::default()
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.terminated.len()
    }

    /// True when no row was accepted yet.
    pub fn is_empty(&self) -> bool {
        self.terminated.is_empty()
    }

    /// Empties the batch, keeping allocations.
    pub fn clear(&mut self) {
        self.obs.clear();
        self.next_obs.clear();
        self.actions.clear();
        self.actor_logp.clear();
        self.env_rewards.clear();
        self.episode_step.clear();
        self.terminated.clear();
        self.truncated.clear();
        self.segments.clear();
        self.episodes.clear();
    }

    /// Appends a fragment's rows. Returns `false` (and appends nothing) if any value is not
    /// finite — a corrupted fragment never enters an update.
    pub fn push_fragment(&mut self, h: &FragmentHeader, rows: &[f32]) -> bool {
        let l = RowLayout::new(self.obs_dim, self.act_dim);
        let stride = l.stride();
        let (k, n) = (h.n_envs as usize, h.n_steps as usize);
        if h.obs_dim as usize != self.obs_dim
            || h.act_dim as usize != self.act_dim
            || rows.len() != k * n * stride
        {
            return false;
        }
        for r in rows.chunks_exact(stride) {
            let finite = r[..l.episode_return()].iter().all(|x| x.is_finite())
                && r[l.episode_len()..].iter().all(|x| x.is_finite());
            if !finite {
                return false;
            }
        }
        for e in 0..k {
            self.segments.push(Segment {
                start: self.len(),
                len: n,
                actor: h.actor_id,
                env: e as u32,
                seq: h.seq,
            });
            for t in 0..n {
                let r = &rows[(e * n + t) * stride..(e * n + t + 1) * stride];
                self.obs.extend_from_slice(&r[..self.obs_dim]);
                self.actions
                    .extend_from_slice(&r[l.action()..l.action() + self.act_dim]);
                self.next_obs
                    .extend_from_slice(&r[l.next_obs()..l.next_obs() + self.obs_dim]);
                self.actor_logp.push(r[l.logp()]);
                self.env_rewards.push(r[l.reward()]);
                self.episode_step.push(r[l.episode_step()] as u32);
                self.terminated.push(r[l.terminated()] != 0.0);
                self.truncated.push(r[l.truncated()] != 0.0);
                let ret = r[l.episode_return()];
                if ret.is_finite() {
                    self.episodes
                        .push((f64::from(ret), r[l.episode_len()] as u32));
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fragment_rows_land_env_major_and_corrupt_ones_are_refused() {
        let l = RowLayout::new(2, 1);
        let (k, n) = (2usize, 3usize);
        let mut rows = vec![0.0f32; k * n * l.stride()];
        for e in 0..k {
            for t in 0..n {
                let r = &mut rows[(e * n + t) * l.stride()..(e * n + t + 1) * l.stride()];
                r[0] = (10 * e + t) as f32;
                r[l.episode_return()] = if t == 2 { 5.0 } else { f32::NAN };
                r[l.episode_len()] = if t == 2 { 3.0 } else { 0.0 };
                r[l.terminated()] = if t == 2 { 1.0 } else { 0.0 };
            }
        }
        let h = FragmentHeader {
            n_envs: k as u32,
            n_steps: n as u32,
            obs_dim: 2,
            act_dim: 1,
            actor_id: 7,
            seq: 4,
            ..Default::default()
        };
        let mut b = Batch::new(2, 1);
        assert!(b.push_fragment(&h, &rows));
        assert_eq!(b.len(), 6);
        assert_eq!(
            b.segments,
            vec![
                Segment {
                    start: 0,
                    len: 3,
                    actor: 7,
                    env: 0,
                    seq: 4
                },
                Segment {
                    start: 3,
                    len: 3,
                    actor: 7,
                    env: 1,
                    seq: 4
                }
            ]
        );
        assert_eq!(b.obs[2 * 4], 11.0);
        assert_eq!(b.episodes, vec![(5.0, 3), (5.0, 3)]);
        rows[1] = f32::INFINITY;
        assert!(!b.push_fragment(&h, &rows));
        assert_eq!(b.len(), 6, "nothing of a corrupted fragment is kept");
    }
}
