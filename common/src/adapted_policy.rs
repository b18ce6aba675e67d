//! A deployable policy made of three networks, `a_x = ψ(π_y(φ(z_x)))`: GAMA-PA's zero-shot
//! adaptation (a state map φ into the expert domain, the expert-domain policy π_y, an action
//! map ψ back), as the learner trains it (`dail-learner`'s `gama_pa`) and as actors evaluate it.
//!
//! It travels to the actors as one flat `[f32]` ([`AdaptedModel::to_flat`]), which describes
//! itself: every network's layer sizes and activation, the normaliser and both action spaces.

use serde::{Deserialize, Serialize};

use crate::logits::{argmax, softmax_in_place};
use crate::nn::{Activation, Mlp, NnError};
use crate::normalizer::ObsNormalizer;
use crate::policy::ActionHead;

/// A network by its sizes, hidden activation and flat parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedNet {
    /// Layer widths, input first.
    pub sizes: Vec<usize>,
    /// Hidden activation.
    pub activation: Activation,
    /// Flat parameters (see [`crate::nn`]).
    pub params: Vec<f32>,
}

impl SavedNet {
    /// The saved form of a network.
    pub fn of(m: &Mlp) -> Self {
        Self {
            sizes: m.sizes().to_vec(),
            activation: m.activation(),
            params: m.params(),
        }
    }

    /// The network back.
    pub fn build(&self) -> Result<Mlp, NnError> {
        Mlp::from_params(&self.sizes, self.activation, &self.params)
    }
}

/// The learner domain's action space in a saved model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SavedAction {
    /// `n` discrete actions.
    Discrete(usize),
    /// A box with these bounds.
    Continuous {
        /// Lower bounds.
        low: Vec<f32>,
        /// Upper bounds.
        high: Vec<f32>,
    },
}

/// The saved adapted policy: everything `ψ ∘ π_y ∘ φ` needs to act.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptedModel {
    /// Normaliser of learner-domain observations (φ's input).
    pub learner_norm: ObsNormalizer,
    /// φ: normalised learner observation → normalised expert observation.
    pub state_map: SavedNet,
    /// π_y's network (normalised expert observation → logits or means).
    pub expert_policy: SavedNet,
    /// π_y's action head.
    pub expert_head: ActionHead,
    /// ψ: expert action vector → learner action logits or pre-tanh values.
    pub action_map: SavedNet,
    /// The learner domain's action space.
    pub learner_action: SavedAction,
}

/// The adapted policy, ready to act.
#[derive(Clone)]
pub struct AdaptedPolicy {
    norm: ObsNormalizer,
    phi: Mlp,
    pi: Mlp,
    pi_head: ActionHead,
    psi: Mlp,
    learner: SavedAction,
}

/// A flat encoding that does not describe a valid adapted policy.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum AdaptedPolicyError {
    /// The flat vector ended early, or has floats left over.
    #[error("flat adapted policy of {len} floats is malformed at offset {at}")]
    Malformed {
        /// Length of the flat vector.
        len: usize,
        /// Where decoding failed.
        at: usize,
    },
    /// A network's sizes and parameters disagree.
    #[error("adapted policy: {0}")]
    Net(#[from] NnError),
}

fn activation_code(a: Activation) -> f32 {
    match a {
        Activation::Tanh => 0.0,
        Activation::Relu => 1.0,
    }
}

impl AdaptedModel {
    /// Builds the policy.
    pub fn policy(&self) -> Result<AdaptedPolicy, NnError> {
        Ok(AdaptedPolicy {
            norm: self.learner_norm.clone(),
            phi: self.state_map.build()?,
            pi: self.expert_policy.build()?,
            pi_head: self.expert_head.clone(),
            psi: self.action_map.build()?,
            learner: self.learner_action.clone(),
        })
    }

    /// The flat wire form: `[clip, dim, mean…, var…]`, then per network (φ, π_y, ψ)
    /// `[layers, sizes…, activation, params…]`, then π_y's head `[kind, n]` (0 categorical, 1
    /// Gaussian) and the learner action space `[kind, dim, low…, high…]` (0 discrete, 1 box).
    /// Integers are exact in f32 (all are far below 2²⁴).
    pub fn to_flat(&self) -> Vec<f32> {
        let n = &self.learner_norm;
        let mut out = vec![n.clip, n.dim() as f32];
        out.extend_from_slice(&n.mean);
        out.extend_from_slice(&n.var);
        for net in [&self.state_map, &self.expert_policy, &self.action_map] {
            out.push(net.sizes.len() as f32);
            out.extend(net.sizes.iter().map(|&s| s as f32));
            out.push(activation_code(net.activation));
            out.extend_from_slice(&net.params);
        }
        match self.expert_head {
            ActionHead::Categorical { n } => out.extend([0.0, n as f32]),
            ActionHead::Gaussian { dim } => out.extend([1.0, dim as f32]),
        }
        match &self.learner_action {
            SavedAction::Discrete(n) => out.extend([0.0, *n as f32]),
            SavedAction::Continuous { low, high } => {
                out.extend([1.0, low.len() as f32]);
                out.extend_from_slice(low);
                out.extend_from_slice(high);
            }
        }
        out
    }

    /// Reads [`AdaptedModel::to_flat`] back.
    pub fn from_flat(flat: &[f32]) -> Result<Self, AdaptedPolicyError> {
        let mut at = 0usize;
        let bad = |at| AdaptedPolicyError::Malformed {
            len: flat.len(),
            at,
        };
        let mut take = |n: usize| -> Result<&[f32], AdaptedPolicyError> {
            let s = flat.get(at..at + n).ok_or(bad(at))?;
            at += n;
            Ok(s)
        };
        let head = take(2)?;
        let (clip, dim) = (head[0], head[1] as usize);
        let mean = take(dim)?.to_vec();
        let var = take(dim)?.to_vec();
        let mut nets = vec![];
        for _ in 0..3 {
            let layers = take(1)?[0] as usize;
            let sizes: Vec<usize> = take(layers)?.iter().map(|&s| s as usize).collect();
            let activation = match take(1)?[0] {
                0.0 => Activation::Tanh,
                _ => Activation::Relu,
            };
            let count: usize = sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
            let params = take(count)?.to_vec();
            nets.push(SavedNet {
                sizes,
                activation,
                params,
            });
        }
        let h = take(2)?;
        let expert_head = if h[0] == 0.0 {
            ActionHead::Categorical { n: h[1] as usize }
        } else {
            ActionHead::Gaussian { dim: h[1] as usize }
        };
        let a = take(2)?;
        let learner_action = if a[0] == 0.0 {
            SavedAction::Discrete(a[1] as usize)
        } else {
            let d = a[1] as usize;
            let low = take(d)?.to_vec();
            let high = take(d)?.to_vec();
            SavedAction::Continuous { low, high }
        };
        if at != flat.len() {
            return Err(bad(at));
        }
        let mut nets = nets.into_iter();
        let mut next = || nets.next().expect("three networks decoded");
        let model = AdaptedModel {
            learner_norm: ObsNormalizer { mean, var, clip },
            state_map: next(),
            expert_policy: next(),
            expert_head,
            action_map: next(),
            learner_action,
        };
        model.policy()?;
        Ok(model)
    }
}

impl AdaptedPolicy {
    /// Writes the action for one raw learner-domain observation (a discrete action as its
    /// index): argmax of ψ's logits, or `mid + half·tanh` onto the action box (the raw value
    /// on an unbounded axis).
    pub fn act(&self, obs: &[f32], action: &mut [f32]) {
        let mut z = vec![0.0; obs.len()];
        self.norm.apply(obs, &mut z);
        let h = self.phi.forward(&z, 1);
        let mut u = self.pi.forward(&h, 1);
        if let ActionHead::Categorical { n } = self.pi_head {
            u.chunks_mut(n).for_each(softmax_in_place);
        }
        let r = self.psi.forward(&u, 1);
        match &self.learner {
            SavedAction::Discrete(_) => action[0] = argmax(&r) as f32,
            SavedAction::Continuous { low, high } => {
                for (j, a) in action.iter_mut().enumerate() {
                    *a = match mid_half(low, high, j) {
                        Some((m, h)) => m + h * r[j].tanh(),
                        None => r[j],
                    };
                }
            }
        }
    }
}

/// `(mid, half)` of dimension `j` of a bounded action box (`None` on an unbounded axis).
pub fn mid_half(low: &[f32], high: &[f32], j: usize) -> Option<(f32, f32)> {
    let (l, h) = (*low.get(j)?, *high.get(j)?);
    (l.is_finite() && h.is_finite() && h > l).then(|| ((l + h) / 2.0, (h - l) / 2.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn model(head: ActionHead, learner: SavedAction) -> AdaptedModel {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        let out = match &learner {
            SavedAction::Discrete(n) => *n,
            SavedAction::Continuous { low, .. } => low.len(),
        };
        let net = |sizes: &[usize], rng: &mut rand::rngs::StdRng| {
            SavedNet::of(&Mlp::new(sizes, Activation::Tanh, 1.0, rng))
        };
        AdaptedModel {
            learner_norm: ObsNormalizer {
                mean: vec![0.1, -0.2, 0.3, 0.0],
                var: vec![1.5, 0.5, 2.0, 1.0],
                clip: 5.0,
            },
            state_map: net(&[4, 8, 3], &mut rng),
            expert_policy: net(&[3, 8, head.out_dim()], &mut rng),
            expert_head: head.clone(),
            action_map: net(&[head.out_dim(), 8, out], &mut rng),
            learner_action: learner,
        }
    }

    #[test]
    fn the_flat_form_round_trips_and_acts_the_same() {
        for (head, learner) in [
            (ActionHead::Gaussian { dim: 1 }, SavedAction::Discrete(2)),
            (
                ActionHead::Categorical { n: 3 },
                SavedAction::Continuous {
                    low: vec![-2.0, 0.0],
                    high: vec![2.0, f32::INFINITY],
                },
            ),
        ] {
            let m = model(head, learner);
            let flat = m.to_flat();
            let back = AdaptedModel::from_flat(&flat).unwrap();
            assert_eq!(back, m);
            let (p, q) = (m.policy().unwrap(), back.policy().unwrap());
            let obs = [0.3, -1.0, 2.0, 0.5];
            let (mut a, mut b) = (vec![0.0; 2], vec![0.0; 2]);
            p.act(&obs, &mut a);
            q.act(&obs, &mut b);
            assert_eq!(a, b);
            assert!(AdaptedModel::from_flat(&flat[..flat.len() - 1]).is_err());
            let mut longer = flat.clone();
            longer.push(0.0);
            assert!(AdaptedModel::from_flat(&longer).is_err());
        }
    }

    #[test]
    fn continuous_actions_land_in_the_box() {
        let m = model(
            ActionHead::Gaussian { dim: 1 },
            SavedAction::Continuous {
                low: vec![-2.0],
                high: vec![2.0],
            },
        );
        let p = m.policy().unwrap();
        let mut a = [0.0];
        for x in [-50.0, 0.0, 50.0] {
            p.act(&[x, x, x, x], &mut a);
            assert!((-2.0..=2.0).contains(&a[0]), "{a:?}");
        }
    }
}
