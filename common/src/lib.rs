//! Shared pieces of DAIL-GAN: configuration, wire messages, transport and networks.
//!
//! - [`adapted_policy`]: GAMA-PA's deployable `ψ ∘ π_y ∘ φ` and its flat wire form;
//! - [`atomic_write`]: every file reaches its name atomically (temporary file, fsync, rename);
//! - [`checkpoint`]: learner checkpoints (safetensors + JSON metadata, one checksum, atomic);
//! - [`config`]: the run configuration (TOML, every key documented, unknown keys refused);
//! - [`config_doc`]: the config as TOML with every key's doc comment (`dail config`, `configs/`);
//! - [`wire`]: every message that crosses a process boundary (`#[repr(C)]`, zero-copy);
//! - [`transport`]: the iceoryx2 services of a run, built by one function, ipc or in-process;
//! - `bridge` (feature `link`): the run's services extended to other hosts through iceoryx2's
//!   link over Zenoh;
//! - [`logits`]: sigmoid, softplus, softmax (and its backward), log-sum-exp, argmax;
//! - [`heap`]: glibc's `malloc` told to keep freed memory (the learner's batch buffers);
//! - [`nn`]: run-time-width MLPs on dfdx, the only module that names dfdx types;
//! - [`dail_gan_tp_config`]: the third-person DAIL-GAN's hyper-parameters (`[dail_gan_tp]`);
//! - [`gwil_config`]: GWIL's hyper-parameters (`[gwil]`);
//! - [`gama_pa_config`]: the GAMA-PA baseline's hyper-parameters;
//! - [`demos`]: expert demonstrations (`.npz` + JSON metadata), validated on load;
//! - [`dapg`]: the DAPG expert policies of the Adroit tasks (loading, forward pass);
//! - [`normalizer`]: running observation statistics shared by learner and actors;
//! - [`policy`]: the stochastic policy (categorical / diagonal Gaussian) and its Fisher products;
//! - [`eval_result`]: evaluation episodes' outcomes and their summary;
//! - [`env_spec`]: the environment registry (ids, shapes, action spaces, time limits);
//! - [`seeding`]: the run's random streams, functions of (seed, owner, purpose, index);
//! - [`torch_names`]: checkpoint networks named as `torch.nn.Sequential` names them, and the
//!   metadata that rebuilds the policy without this code base;
//! - [`logits`]: sigmoid, softplus, softmax, log-sum-exp and argmax, in one place.
pub mod adapted_policy;
pub mod atomic_write;
#[cfg(feature = "link")]
pub mod bridge;
pub mod checkpoint;
pub mod config;
pub mod config_doc;
pub mod dail_gan_config;
pub mod dail_gan_tp_config;
pub mod dapg;
pub mod demos;
pub mod env_spec;
pub mod error;
pub mod eval_result;
pub mod gama_pa_config;
pub mod gwil_config;
pub mod heap;
pub mod logits;
pub mod nn;
pub mod normalizer;
pub mod policy;
pub mod seeding;
pub mod torch_names;
pub mod transport;
pub mod wire;

pub use error::CommonError;
