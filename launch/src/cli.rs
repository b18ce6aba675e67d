//! The command line (the only place in the project that parses one).

use std::path::PathBuf;

use clap::builder::PossibleValuesParser;
use clap::{Args, Parser, Subcommand, ValueEnum};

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
    ///
    /// Shows a progress bar on a terminal (update, env steps, steps/s, last evaluation, ETA) and
    /// one plain line every 10 s otherwise; `--quiet` shows neither. The run directory gets
    /// config.toml, metrics.jsonl, metrics.csv, checkpoints/, final_policy.json, summary.json;
    /// the summary is printed as JSON on stdout at the end.
    #[command(
        after_help = "Examples:\n  dail train --task cartpole --algo trpo --actors 2 --seed 0 --out runs/cp0\n  dail train --config configs/pendulum-cartpole.toml --out runs/pc0\n  dail train --task acrobot --total-steps 20000 --serial --quiet --out runs/ac0\n  dail train --config configs/cartpole.toml --seed 3 --dry-run    # print the resolved config"
    )]
    Train(TrainArgs),
    /// Continue a run from its newest valid checkpoint, with the same or another actor count.
    #[command(
        after_help = "Examples:\n  dail resume --run runs/cp0 --actors 4\n  dail resume --run runs/cp0 --total-steps 400000   # train longer than planned"
    )]
    Resume(ResumeArgs),
    /// Change the number of actors of a running training (they join or leave; no restart).
    #[command(after_help = "Example:\n  dail scale --run runs/cp0 --actors 4")]
    Scale(ScaleArgs),
    /// Re-evaluate a saved run with deterministic actions; writes eval.md and eval.json into
    /// the run directory.
    #[command(
        after_help = "Examples:\n  dail eval --run runs/cp0\n  dail eval --run runs/cp0 --episodes 100 --json"
    )]
    Eval(EvalArgs),
    /// Print a saved policy's deterministic actions for given observations, one JSON line each.
    ///
    /// From a checkpoint file alone (its tensors and metadata, as a PyTorch user loads them) or
    /// from a run's final policy. Discrete actions: {"logits": [...], "action": K}, K the argmax;
    /// continuous: {"mean": [...], "action": [...]}, the mean as the network outputs it and the
    /// action clipped to the action bounds, as the environment executes it. Observations are
    /// raw (the policy's normaliser is applied), as a JSON array, an array of arrays, or with
    /// --obs-file one array per line.
    #[command(
        after_help = "Examples:\n  dail act --checkpoint runs/cp0/checkpoints/ckpt-00000012.safetensors --obs '[0.01, 0.2, -0.03, -0.3]'\n  dail act --run runs/pd0 --obs '[[1, 0, 0], [0, 1, 0.5]]'\n  dail act --run runs/pd0 --obs-file obs.jsonl > actions.jsonl"
    )]
    Act(ActArgs),
    /// Plot learning curves of runs, or one run's behaviour beside its expert demonstration.
    ///
    /// Learning curves (a 1280×480 PNG): the evaluation return (left) and the training episodes'
    /// return (right) against trained env steps. Runs whose configs differ only in seed (and
    /// actor count, transport, supervision) form one group: its mean is drawn as a line and its
    /// min–max across seeds as a band; a run that stopped because it reached its target keeps
    /// its last evaluation to the end of the plot.
    ///
    /// `--trace` (a 1280×800 PNG, one run): the states and actions over time of the first expert
    /// demonstration (left) and of one deterministic episode of the run's final policy in the
    /// learner domain (right), as Figures 4–6 of the paper.
    #[command(
        after_help = "Examples:\n  dail plot --run runs/cp0                                  # -> runs/cp0/learning_curve.png\n  dail plot --run runs/pc-s0 runs/pc-s1 runs/pc-s2 --out pc.png   # seeds: mean and band\n  dail plot --run runs/pc-s0 --trace                        # -> runs/pc-s0/trace.png"
    )]
    Plot(PlotArgs),
    /// Render frames of deterministic Adroit episodes into a PNG strip (as the paper's Figures
    /// 7–8).
    ///
    /// One row per episode, one column per frame (320×240 each), the frames evenly spaced from
    /// the reset state to the end of the 200-step episode. With --run: the run's final policy in
    /// its learner domain, from the starts of its final evaluation. With --policy expert: the
    /// task's DAPG expert policy (shared/data/adroit/), in the expert domain unless --domain
    /// learner. Offscreen through EGL (Mesa; about 46 ms a frame on a CPU).
    #[command(
        after_help = "Examples:\n  dail render --run runs/door-dg-s0                        # -> runs/door-dg-s0/frames.png\n  dail render --policy expert --task hammer --frames 6 --out hammer.png\n  dail render --policy expert --task door --domain learner --episodes 2"
    )]
    Render(RenderArgs),
    /// Print the full default config of a task, every key with its documentation.
    ///
    /// The defaults are the task's (and algorithm's) defaults of this build; `dail train
    /// --config FILE` loads the output as it is or edited. `configs/` holds one file per task,
    /// written by `dail config --all configs` (scripts/gen_configs.sh).
    #[command(
        after_help = "Examples:\n  dail config --task pendulum-cartpole > my.toml        # edit, then: dail train --config my.toml\n  dail config --task cartpole --algo gail\n  dail config --all configs                            # one file per task (scripts/gen_configs.sh)"
    )]
    Config(ConfigArgs),
    /// Collect expert demonstrations (successful episodes only) from a trained or new expert.
    ///
    /// Classic control: rolls out a TRPO expert (trained first unless --run names one). Adroit,
    /// from the DAPG data (shared/data/adroit/, from the repository aravindr93/hand_dapg):
    /// `door` re-simulates the first 20 of the 25 human demonstrations from their recorded
    /// start states in the expert domain, whole (223–300 steps); `hammer` rolls out the DAPG
    /// expert policy's mean actions and keeps 20 successful episodes (the D4RL rule). The Adroit
    /// sets go to third_party/demos/ by default (git-ignored: derived from the DAPG data), where
    /// the door and hammer tasks look for them.
    #[command(
        after_help = "Examples:\n  dail demos --env pendulum --out demos/pendulum.npz            # trains a TRPO expert first\n  dail demos --env cartpole --run runs/cp0 --out demos/cartpole.npz\n  dail demos --env door                                        # -> third_party/demos/door.npz\n  dail demos --env hammer --dapg shared/data/adroit/hammer_expert_policy.npz"
    )]
    Demos(DemosArgs),
    /// Run (or collect) seeds × tasks × methods and write a Table-3-style report.
    ///
    /// Writes report.md, results.json and curves-TASK.png (every method's mean and min–max band
    /// over seeds) into --out; runs that finished already are collected, not trained again.
    #[command(
        after_help = "Examples:\n  dail report --out reports/low-dim                       # all tasks, all methods, 5 seeds\n  dail report --tasks pendulum-cartpole --methods dail-gan const+1 --seeds 0 1 --out reports/pc\n  dail report --out reports/low-dim --collect-only        # redraw tables and plots, train nothing\n  dail report --out reports/low-dim --methods gail --keep-others   # rerun one column, keep the rest"
    )]
    Report(ReportArgs),
    /// Environment tools.
    #[command(
        after_help = "Example:\n  dail env replay --env CartPole-v1 --init-state '[0,0,0.01,0]' --actions acts.txt"
    )]
    Env {
        /// What to do with an environment.
        #[command(subcommand)]
        command: EnvCommand,
    },
    /// Throughput benchmarks: env steps/s, rollout steps/s, transport ingest (JSON lines).
    #[command(after_help = "Example:\n  dail bench --seconds 3")]
    Bench(BenchArgs),
    /// Join a training on another host: start N actors here and the bridge that links this
    /// host's shared memory to the learner host (`dail train --listen` prints this command).
    ///
    /// The run's config and unique actor ids come from the learner host; the actors follow
    /// its policy versions and restarts as local ones do. If the bridge dies it is restarted
    /// and the actors rejoin. Ends when the training ends. Needs a build with `--features
    /// link`.
    #[command(
        after_help = "Example:\n  dail actors --connect tcp/10.0.0.1:7447 --run-id door-4242-0a1b2c3d --actors 8"
    )]
    Actors(RemoteActorsArgs),
    /// (internal) The bridge of a host with actors of a run on other hosts.
    #[command(hide = true)]
    Bridge(RoleArgs),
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
        after_help = "Examples:\n  printf '0\\n1\\n1\\n' > acts.txt\n  dail env replay --env CartPole-v1 --init-state '[0,0,0.01,0]' --actions acts.txt\n  dail env replay --env AdroitHandDoor-v1 --domain learner --init-state \"$(cat door-state.json)\" --actions door-actions.txt"
    )]
    Replay(ReplayArgs),
}

/// Arguments of `dail train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Task: cartpole, acrobot, pendulum (single domain), EXPERT-LEARNER: pendulum-acrobot,
    /// pendulum-cartpole, acrobot-cartpole, acrobot-pendulum, or door, hammer (Adroit; the
    /// learner domain's physics shifted), or the dm_control swing-ups: dmc-pendulum,
    /// dmc-cartpole, dmc-acrobot (single domain), dmc-pendulum-cartpole, dmc-pendulum-acrobot,
    /// dmc-acrobot-cartpole.
    #[arg(long)]
    pub task: Option<String>,
    /// Algorithm: trpo, dail-gan, dail-gan-tp (third-person: also the expert domain's
    /// random-policy episodes), gwil (Gromov-Wasserstein imitation from one expert-domain
    /// demonstration), gail, bc, const-reward, random, gama-pa.
    #[arg(long)]
    pub algo: Option<String>,
    /// Number of actor processes (with --listen: the actors, on any host, training waits for
    /// before it starts).
    #[arg(long)]
    pub actors: Option<usize>,
    /// Master seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Serve actors on other hosts: the learner host's bridge listens on this Zenoh endpoint
    /// (e.g. `tcp/0.0.0.0:7447`; sets `transport.listen`) and prints the `dail actors`
    /// command to run there. Needs a build with `--features link`.
    #[arg(long)]
    pub listen: Option<String>,
    /// With --listen: actor processes started on this host (default: --actors; 0: every
    /// actor on other hosts).
    #[arg(long, requires = "listen")]
    pub local_actors: Option<usize>,
    /// The iceoryx2 domain of this host's processes (sets `transport.domain`; two domains on
    /// one machine share no shared memory, as two hosts).
    #[arg(long)]
    pub domain: Option<String>,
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
    /// No progress bar or progress lines, no banner; only warnings and errors on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the resolved config (task defaults, then the file, then the flags) and exit.
    #[arg(long)]
    pub dry_run: bool,
}

/// Arguments of `dail plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Run directories written by `dail train` (several: seeds and methods side by side).
    #[arg(long, num_args = 1.., required = true)]
    pub run: Vec<PathBuf>,
    /// Output PNG (default with one run: RUN/learning_curve.png, or RUN/trace.png).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Plot one run's behaviour (states and actions over time) beside its expert demonstration.
    #[arg(long)]
    pub trace: bool,
    /// `--trace`: the expert demonstrations to show (default: the run's `demos.expert`).
    #[arg(long, requires = "trace")]
    pub demos: Option<PathBuf>,
}

/// Arguments of `dail render`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["run", "policy"])))]
pub struct RenderArgs {
    /// Run directory written by `dail train` (door or hammer): render its final policy.
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// `expert`: render the task's DAPG expert policy (needs --task).
    #[arg(long, value_parser = ["expert"], requires = "task")]
    pub policy: Option<String>,
    /// With --policy expert: door or hammer.
    #[arg(long, conflicts_with = "run")]
    pub task: Option<String>,
    /// Domain to render in: expert or learner (default: learner for a run, expert for the
    /// DAPG expert).
    #[arg(long, value_parser = ["expert", "learner"])]
    pub domain: Option<String>,
    /// Episodes (rows of the strip).
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Frames per episode (columns).
    #[arg(long, default_value_t = 8)]
    pub frames: usize,
    /// With --policy expert: the seed whose final-evaluation starts are shown.
    #[arg(long, default_value_t = 0, conflicts_with = "run")]
    pub seed: u64,
    /// Output PNG (default: RUN/frames.png, or runs/frames-TASK-expert.png).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Arguments of `dail config`.
#[derive(Debug, Args)]
pub struct ConfigArgs {
    /// Task (see `dail train --help`); default cartpole.
    #[arg(long, conflicts_with = "all")]
    pub task: Option<String>,
    /// Algorithm (default: trpo for a single-domain task, dail-gan for a cross-domain one and
    /// for door and hammer, whose learner domain has shifted physics).
    #[arg(long, conflicts_with = "all")]
    pub algo: Option<String>,
    /// Write DIR/TASK.toml for every task of this build instead of printing one.
    #[arg(long, value_name = "DIR")]
    pub all: Option<PathBuf>,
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

/// Arguments of `dail act`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("policy").required(true).args(["checkpoint", "run"])))]
#[command(group(clap::ArgGroup::new("input").required(true).args(["obs", "obs_file"])))]
pub struct ActArgs {
    /// A checkpoint file (`RUN/checkpoints/ckpt-UPDATE.safetensors`).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// A run directory: its final policy (final_policy.json with its config.toml).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Observations as JSON: one array of numbers, or an array of such arrays.
    #[arg(long, allow_hyphen_values = true)]
    pub obs: Option<String>,
    /// A file of observations: as --obs, or one JSON array per line.
    #[arg(long)]
    pub obs_file: Option<PathBuf>,
}

/// Arguments of `dail env replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Gymnasium id of the environment.
    #[arg(long, value_parser = PossibleValuesParser::new(dail_actor::env::ENV_IDS))]
    pub env: String,
    /// Physics to replay in.
    #[arg(long, value_enum, default_value_t = ReplayDomain::Nominal)]
    pub domain: ReplayDomain,
    /// Initial physical state as a JSON array (Gymnasium's `env.unwrapped.state`; the MuJoCo
    /// envs: qpos then qvel, the Adroit ones then the position of the body their reset moves).
    #[arg(long, allow_hyphen_values = true)]
    pub init_state: String,
    /// File with one JSON action per line.
    #[arg(long)]
    pub actions: PathBuf,
}

/// The physics `dail env replay` steps an env in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ReplayDomain {
    /// The env as registered (Gymnasium's, gymnasium-robotics').
    Nominal,
    /// The `[learner_domain]` physics of the task whose learner trains in this env (`dail
    /// config --task door` shows Door's). Refused for an env whose physics no task shifts (the
    /// classic-control envs).
    Learner,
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
    /// No progress bar or progress lines, no banner; only warnings and errors on stderr.
    #[arg(long, short)]
    pub quiet: bool,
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

/// Arguments of `dail actors`.
#[derive(Debug, Args)]
pub struct RemoteActorsArgs {
    /// The learner host's Zenoh endpoint (`dail train --listen`'s), e.g. `tcp/10.0.0.1:7447`.
    #[arg(long)]
    pub connect: String,
    /// The run id of the training to join (the learner host's RUN/run_id).
    #[arg(long)]
    pub run_id: String,
    /// Actor processes on this host.
    #[arg(long)]
    pub actors: usize,
    /// The iceoryx2 domain of this host's processes (default: iceoryx2's).
    #[arg(long)]
    pub domain: Option<String>,
    /// This host's run directory (config, actor ids, logs; default runs/remote-RUN_ID).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seconds to wait for the learner host's first answer.
    #[arg(long, default_value_t = 60)]
    pub wait_s: u64,
    /// Only warnings and errors on stderr.
    #[arg(long, short)]
    pub quiet: bool,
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
    /// Threads of the network computations (rayon's pool), as `[run] learner_threads` gives
    /// the learner; the env and rollout benchmarks are single-threaded either way.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// `scaling/door`: also draw the model's curve and the measured points into this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Arguments of the internal bench publisher.
#[derive(Debug, Args)]
pub struct BenchPublisherArgs {
    /// Run id of the benchmark services.
    #[arg(long)]
    pub run_id: Option<String>,
    /// Or the services of a run directory (its domain, its bridge; `link/…` benchmarks).
    #[arg(long, conflicts_with = "run_id")]
    pub run: Option<PathBuf>,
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
    /// Echo mode (`transport/round_trip`): answer every new weights version with one fragment
    /// carrying that version, instead of publishing as fast as possible.
    #[arg(long)]
    pub echo: bool,
}

/// Arguments of `dail demos`.
#[derive(Debug, Args)]
pub struct DemosArgs {
    /// Expert domain: cartpole, acrobot, pendulum, door, hammer, dmc-pendulum, dmc-cartpole or
    /// dmc-acrobot.
    #[arg(long)]
    pub env: String,
    /// Output `.npz` (the metadata goes beside it as `<stem>.json`); default: where the task
    /// looks for it (demos/ENV.npz, third_party/demos/ENV.npz for door and hammer).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Take the expert from this trained run instead of training one (classic control,
    /// dm_control).
    #[arg(long, conflicts_with = "dapg")]
    pub run: Option<PathBuf>,
    /// Record a hand-made expert instead of a TRPO one: dmc-pendulum, the swing-up controller
    /// (energy pumping, then a PD catch; TRPO does not learn this sparse-reward task in its
    /// budget); dmc-acrobot, a sampling planner on the env's own simulator with an LQR catch
    /// (TRPO's expert touches the target but never holds the arm up; about 22 s an episode).
    #[arg(long, conflicts_with_all = ["run", "dapg"])]
    pub scripted: bool,
    /// The wrong-expert control's episodes: a uniform-random policy in the env (the task's
    /// expert domain), every episode kept; default output demos/ENV-random.npz, where
    /// `[demos] wrong_expert = true` looks for it.
    #[arg(long, conflicts_with_all = ["run", "dapg", "scripted"])]
    pub random: bool,
    /// door / hammer: the DAPG file to convert (default: door_human_demos.npz /
    /// hammer_expert_policy.npz in shared/data/adroit/ beside the workspace, or under
    /// $DAIL_SHARED_DIR/data/adroit/).
    #[arg(long)]
    pub dapg: Option<PathBuf>,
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
    /// Methods (default: all: trpo dail-gan dail-gan-neutral dail-gan-coop dail-gan-coop-abs gail bc const+1 const-1 random).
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
    /// Rerun some methods and keep the rest: the (task, method) rows of the results.json
    /// already in --out that this command does not run stay in the tables (their runs need
    /// not be there); the learning-curve plots are not redrawn.
    #[arg(long)]
    pub keep_others: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// `dail env replay --help` lists every registered env, from the registry itself.
    #[test]
    fn env_replay_help_names_every_registered_env() {
        let mut cli = Cli::command();
        let replay = cli
            .find_subcommand_mut("env")
            .and_then(|c| c.find_subcommand_mut("replay"))
            .expect("dail env replay");
        let help = replay.render_long_help().to_string();
        for id in dail_actor::env::ENV_IDS {
            assert!(
                help.contains(id),
                "`dail env replay --help` does not name {id}:\n{help}"
            );
        }
        assert!(help.contains("learner"), "{help}");
    }
}
