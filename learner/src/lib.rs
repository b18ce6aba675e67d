//! Learner side of DAIL-GAN: the on-policy batch, TRPO and the learner process loop.
//!
//! - [`rollout`]: fragments gathered into a batch, per-env segments for GAE;
//! - [`trpo`]: the TRPO update, top to bottom;
//! - [`dail_gan`]: DAIL-GAN's F, G, D and reward, top to bottom;
//! - [`dail_gan_tp`]: third-person DAIL-GAN's F, behaviour and domain classifiers and reward;
//! - [`algo`]: which reward each algorithm trains on (env, constant, DAIL-GAN and its
//!   third-person variant, GAIL) and BC / random;
//! - [`gwil`]: GWIL's per-step reward from Gromov–Wasserstein couplings of whole episodes;
//! - [`bc`]: behavioural cloning;
//! - [`gromov`]: Gromov–Wasserstein couplings (entropic and exact), as POT computes them, on
//!   [`emd`] (exact optimal transport by the network simplex) and [`dense`] (`f64` matrices);
//! - [`gama_pa`]: the GAMA-PA baseline (alignment, then zero-shot adaptation), top to bottom;
//! - [`learner`]: receive, keep the current version only, update, broadcast;
//! - [`run_files`]: metrics log, saved policy and summary of a run directory.
//!
//! Architecture Invariant: the learner never steps an environment — the actors collect its
//! rows and run its evaluations (`dail-learner` does not depend on `dail-actor`; the
//! integration test `architecture::learner_does_not_depend_on_dail_actor` guards it).
pub mod algo;
pub mod bc;
pub mod dail_gan;
pub mod dail_gan_tp;
pub mod dense;
pub mod emd;
pub mod error;
pub mod gama_pa;
pub mod gromov;
pub mod gwil;
pub mod learner;
pub mod rollout;
pub mod run_files;
pub mod trpo;

pub use error::{LearnerError, TransportError};
