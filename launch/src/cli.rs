//! The command line (the only place in the project that parses one).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// DAIL-GAN: domain-adaptive imitation learning with a distributed actor–learner system on one
/// machine's shared memory.
#[derive(Debug, Parser)]
#[command(name = "dail", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train: start one learner process and N actor processes.
    #[command(
        after_help = "Examples:\n  dail train --task cartpole --algo trpo --actors 2 --seed 0 --out runs/cp0\n  dail train --config configs/cartpole.toml --out runs/cp1"
    )]
    Train(TrainArgs),
    /// Continue a run from its newest valid checkpoint, with the same or another actor count.
    #[command(after_help = "Example:\n  dail resume --run runs/cp0 --actors 4")]
    Resume(ResumeArgs),
    /// Change the number of actors of a running training (they join or leave; no restart).
    #[command(after_help = "Example:\n  dail scale --run runs/cp0 --actors 4")]
    Scale(ScaleArgs),
    /// Re-evaluate a saved run with deterministic actions.
    #[command(after_help = "Example:\n  dail eval --run runs/cp0 --episodes 100 --json")]
    Eval(EvalArgs),
    /// Collect expert demonstrations (successful episodes only) from a trained or new expert.
    #[command(
        after_help = "Examples:\n  dail demos --env pendulum --out demos/pendulum.npz            # trains a TRPO expert first\n  dail demos --env cartpole --run runs/cp0 --out demos/cartpole.npz"
    )]
    Demos(DemosArgs),
    /// Run (or collect) seeds × tasks × methods and write a Table-3-style report.
    #[command(
        after_help = "Examples:\n  dail report --out reports/low-dim                       # all tasks, all methods, 5 seeds\n  dail report --tasks pendulum-cartpole --methods dail-gan const-reward --seeds 0 1 --out reports/pc"
    )]
    Report(ReportArgs),
    /// Environment tools.
    Env {
        /// What to do with an environment.
        #[command(subcommand)]
        command: EnvCommand,
    },
    /// Throughput benchmarks: env steps/s, rollout steps/s, transport ingest (JSON lines).
    #[command(after_help = "Example:\n  dail bench --seconds 3")]
    Bench(BenchArgs),
    /// (internal) A fragment publisher of `dail bench`.
    #[command(hide = true)]
    BenchPublisher(BenchPublisherArgs),
    /// (internal) The learner process of a run; started by `dail train`.
    #[command(hide = true)]
    Learner(RoleArgs),
    /// (internal) An actor process of a run; started by `dail train`.
    #[command(hide = true)]
    Actor(ActorRoleArgs),
}

/// `dail env …`.
#[derive(Debug, Subcommand)]
pub enum EnvCommand {
    /// Replay an action sequence from a given state; prints one JSON object per step.
    #[command(
        after_help = "Example:\n  printf '0\\n1\\n1\\n' > acts.txt\n  dail env replay --env CartPole-v1 --init-state '[0,0,0.01,0]' --actions acts.txt"
    )]
    Replay(ReplayArgs),
}

/// Arguments of `dail train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Task: cartpole, acrobot or pendulum.
    #[arg(long)]
    pub task: Option<String>,
    /// Algorithm: trpo.
    #[arg(long)]
    pub algo: Option<String>,
    /// Number of actor processes.
    #[arg(long)]
    pub actors: Option<usize>,
    /// Master seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML config file (task defaults, then this file, then the flags above).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run directory (default: runs/TASK-ALGO-sSEED-TIME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Upper bound on trained env steps (overrides `run.total_env_steps`).
    #[arg(long)]
    pub total_steps: Option<u64>,
    /// Run learner and actors in this one process on a fixed schedule (deterministic).
    #[arg(long)]
    pub serial: bool,
}

/// Arguments of `dail eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Run directory written by `dail train`.
    #[arg(long)]
    pub run: PathBuf,
    /// Deterministic episodes.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `dail env replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Gymnasium id: CartPole-v1, Acrobot-v1 or Pendulum-v1.
    #[arg(long)]
    pub env: String,
    /// Initial physical state as a JSON array (Gymnasium's `env.unwrapped.state`).
    #[arg(long, allow_hyphen_values = true)]
    pub init_state: String,
    /// File with one JSON action per line.
    #[arg(long)]
    pub actions: PathBuf,
}

/// Arguments of `dail scale`.
#[derive(Debug, Args)]
pub struct ScaleArgs {
    /// Run directory of a training in progress.
    #[arg(long)]
    pub run: PathBuf,
    /// Actor processes from now on.
    #[arg(long)]
    pub actors: usize,
}

/// Arguments of `dail resume`.
#[derive(Debug, Args)]
pub struct ResumeArgs {
    /// Run directory written by `dail train`.
    #[arg(long)]
    pub run: PathBuf,
    /// Actor processes from now on (default: as before).
    #[arg(long)]
    pub actors: Option<usize>,
    /// New upper bound on trained env steps (to train longer than first planned).
    #[arg(long)]
    pub total_steps: Option<u64>,
    /// Resume a `--serial` run in this one process (bit-identical to an uninterrupted run).
    #[arg(long)]
    pub serial: bool,
}

/// Arguments of the internal learner role.
#[derive(Debug, Args)]
pub struct RoleArgs {
    /// Run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Continue from the newest valid checkpoint.
    #[arg(long)]
    pub resume: bool,
}

/// Arguments of the internal actor role.
#[derive(Debug, Args)]
pub struct ActorRoleArgs {
    /// Run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Actor index.
    #[arg(long)]
    pub id: usize,
}

/// Arguments of `dail bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Seconds per measurement.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Env copies per actor (rollout and fragment size).
    #[arg(long, default_value_t = 4)]
    pub envs: usize,
    /// Steps per env copy per fragment.
    #[arg(long, default_value_t = 256)]
    pub fragment_steps: usize,
    /// Run only the benchmarks whose name contains this text (e.g. `env/Adroit`).
    #[arg(long)]
    pub only: Option<String>,
}

/// Arguments of the internal bench publisher.
#[derive(Debug, Args)]
pub struct BenchPublisherArgs {
    /// Run id of the benchmark services.
    #[arg(long)]
    pub run_id: String,
    /// Publisher index.
    #[arg(long)]
    pub id: usize,
    /// Env copies per fragment.
    #[arg(long)]
    pub envs: usize,
    /// Steps per env copy per fragment.
    #[arg(long)]
    pub fragment_steps: usize,
    /// Seconds to publish for.
    #[arg(long)]
    pub seconds: f64,
}

/// Arguments of `dail demos`.
#[derive(Debug, Args)]
pub struct DemosArgs {
    /// Expert domain: cartpole, acrobot or pendulum.
    #[arg(long)]
    pub env: String,
    /// Output `.npz` (the metadata goes beside it as `<stem>.json`).
    #[arg(long)]
    pub out: PathBuf,
    /// Take the expert from this trained run instead of training one.
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Successful episodes to keep.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Seed (expert training and rollouts).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Give up after this many rollouts.
    #[arg(long, default_value_t = 1000)]
    pub max_attempts: usize,
}

/// Arguments of `dail report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Output directory (runs, report.md, results.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Tasks (default: pendulum-acrobot pendulum-cartpole acrobot-cartpole acrobot-pendulum).
    #[arg(long, num_args = 1..)]
    pub tasks: Vec<String>,
    /// Methods (default: all: trpo dail-gan dail-gan-neutral dail-gan-coop gail bc const+1 const-1 random).
    #[arg(long, num_args = 1..)]
    pub methods: Vec<String>,
    /// Seeds.
    #[arg(long, num_args = 1.., default_values_t = [0, 1, 2, 3, 4])]
    pub seeds: Vec<u64>,
    /// Actor processes per run.
    #[arg(long, default_value_t = 2)]
    pub actors: usize,
    /// Only collect finished runs; train nothing.
    #[arg(long)]
    pub collect_only: bool,
}
