//! `dail train`: resolves the config, prepares the run directory, starts the learner and the
//! actors as child processes, forwards their logs, shows the progress (`crate::progress`), and
//! stops everything cleanly on Ctrl-C or when one of them fails.

use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use dail_common::config::{one_line, Config};
use dail_learner::learner::CHECKPOINT_DIR;
use dail_learner::run_files::{read_json, Summary, CONFIG_FILE, SUMMARY_FILE};

use crate::cli::{ResumeArgs, ScaleArgs, TrainArgs};
use crate::progress::{eprint, Progress};
use crate::run_dir::RUN_ID_FILE;

/// Marker the learner writes once its services exist and version 0 is published.
pub const READY_FILE: &str = "learner.ready";

/// How long the learner may take to come up.
const LEARNER_START_TIMEOUT: Duration = Duration::from_secs(30);
/// How long children get to exit after shutdown or Ctrl-C before they are killed.
pub(crate) const EXIT_GRACE: Duration = Duration::from_secs(15);

/// How long a child's log may stay open after the child exited.
const LOG_DRAIN: Duration = Duration::from_secs(5);

/// The process-wide Ctrl-C flag; the handler is installed once (`dail report` and `dail demos`
/// train several runs in one process).
pub(crate) fn interrupt_flag() -> Result<Arc<AtomicBool>> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(Arc::clone(f));
    }
    let flag = Arc::new(AtomicBool::new(false));
    let handler_flag = Arc::clone(&flag);
    ctrlc::set_handler(move || handler_flag.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    Ok(Arc::clone(FLAG.get_or_init(|| flag)))
}

/// Resolves the configuration: task defaults, then the config file, then the flags.
pub fn resolve_config(a: &TrainArgs) -> Result<Config> {
    let mut doc = match &a.config {
        Some(path) => {
            if !path.is_file() {
                bail!("config file {} does not exist", path.display());
            }
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("config file {}", path.display()))?;
            toml::from_str::<toml::Table>(&text)
                .map_err(|e| anyhow!("{}: {}", path.display(), one_line(&e.to_string())))?
        }
        None => toml::Table::new(),
    };
    if let Some(t) = &a.task {
        doc.insert("task".into(), toml::Value::String(t.clone()));
    }
    if let Some(x) = &a.algo {
        doc.insert("algo".into(), toml::Value::String(x.clone()));
    }
    if let Some(n) = a.actors {
        doc.insert("actors".into(), toml::Value::Integer(n as i64));
    }
    if let Some(s) = a.seed {
        doc.insert("seed".into(), toml::Value::Integer(s as i64));
    }
    for (key, value) in [("listen", &a.listen), ("domain", &a.domain)] {
        if let Some(v) = value {
            let t = doc
                .entry("transport")
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let Some(t) = t.as_table_mut() {
                t.insert(key.into(), toml::Value::String(v.clone()));
            }
        }
    }
    if let Some(s) = a.total_steps {
        let run = doc
            .entry("run")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let Some(t) = run.as_table_mut() {
            t.insert("total_env_steps".into(), toml::Value::Integer(s as i64));
        }
    }
    let origin = a
        .config
        .as_ref()
        .map_or("command line".to_string(), |p| p.display().to_string());
    let text = toml::to_string(&doc).context("config")?;
    let mut cfg = Config::from_toml_str(&text, &origin, "cartpole")?;
    resolve_demo_paths(&mut cfg)?;
    Ok(cfg)
}

/// Fills empty demo paths with the defaults and makes every path absolute, so the run
/// directory's config is valid from any working directory. `[dail_gan_tp] non_expert` is
/// resolved for `dail-gan-tp` runs only (the others never read it, and keep its default).
fn resolve_demo_paths(cfg: &mut Config) -> Result<()> {
    let cwd = std::env::current_dir().context("working directory")?;
    let (expert_env, learner_env) = (cfg.expert_env_id(), cfg.env_id());
    let wrong_expert = cfg.demos.wrong_expert;
    for (slot, env) in [
        (&mut cfg.demos.expert, expert_env),
        (&mut cfg.demos.learner, learner_env),
    ] {
        if slot.is_empty() {
            *slot = if wrong_expert {
                dail_common::config::random_demo_path(env)
            } else {
                dail_common::config::default_demo_path(env)
            };
        }
        let p = Path::new(slot.as_str());
        if p.is_relative() {
            *slot = cwd.join(p).display().to_string();
        }
    }
    if cfg.algo == "dail-gan-tp" {
        let slot = &mut cfg.dail_gan_tp.non_expert;
        if slot.is_empty() {
            *slot = dail_common::config::random_demo_path(expert_env);
        }
        let p = Path::new(slot.as_str());
        if p.is_relative() {
            *slot = cwd.join(p).display().to_string();
        }
    }
    Ok(())
}

/// A child process with its stderr forwarded line by line under a prefix.
pub(crate) struct ChildProc {
    name: String,
    child: Child,
    last_line: Arc<Mutex<String>>,
    /// Lines held back until [`ChildProc::go_live`] (a start-up failure then reports one line
    /// instead of the child's log plus ours).
    held: Arc<Mutex<Option<Vec<String>>>>,
    forwarder: Option<JoinHandle<()>>,
}

impl ChildProc {
    /// Starts `dail ARGS` in a hidden role; `quiet`: its log is kept to warnings and errors
    /// (unless `RUST_LOG` says otherwise).
    pub(crate) fn spawn(name: &str, args: &[&str], quiet: bool) -> Result<Self> {
        let exe = std::env::current_exe().context("locating the dail executable")?;
        let mut cmd = Command::new(exe);
        if quiet && std::env::var_os("RUST_LOG").is_none() {
            cmd.env("RUST_LOG", "warn");
        }
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        // SAFETY: prctl is async-signal-safe; it makes the child receive SIGTERM when this
        // supervisor dies, so no orphan keeps shared memory alive.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        Self::start(name, cmd)
    }

    /// Starts `cmd` (its stderr piped) and forwards its log.
    fn start(name: &str, mut cmd: Command) -> Result<Self> {
        let mut child = cmd.spawn().with_context(|| format!("starting {name}"))?;
        let stderr = child.stderr.take().expect("piped");
        let last_line = Arc::new(Mutex::new(String::new()));
        let last = Arc::clone(&last_line);
        let prefix = format!("[{name}] ");
        let held = Arc::new(Mutex::new(Some(Vec::new())));
        let hold = Arc::clone(&held);
        let forwarder = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                match hold.lock().expect("not poisoned").as_mut() {
                    Some(buf) => buf.push(format!("{prefix}{line}")),
                    None => eprint(&format!("{prefix}{line}")),
                }
                if !line.trim().is_empty() {
                    *last.lock().expect("not poisoned") = line;
                }
            }
        });
        Ok(Self {
            name: name.to_string(),
            child,
            held,
            last_line,
            forwarder: Some(forwarder),
        })
    }

    /// Prints what was held back and streams from now on.
    pub(crate) fn go_live(&self) {
        if let Some(lines) = self.held.lock().expect("not poisoned").take() {
            for l in lines {
                eprint(&l);
            }
        }
    }

    pub(crate) fn try_wait(&mut self) -> Result<Option<ExitStatus>> {
        Ok(self.child.try_wait()?)
    }

    pub(crate) fn signal(&self, sig: i32) {
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as i32, sig);
        }
    }

    pub(crate) fn wait_for_exit(&mut self, grace: Duration) -> ExitStatus {
        let t0 = Instant::now();
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                self.join();
                return s;
            }
            if t0.elapsed() > grace {
                let _ = self.child.kill();
                let s = self.child.wait().expect("wait after kill");
                self.join();
                return s;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits for the last lines of its log (call after it exited). A log that stays open
    /// beyond [`LOG_DRAIN`] (some other process holds its pipe) is left to its thread, with a
    /// warning, instead of holding up the supervisor forever.
    pub(crate) fn join(&mut self) {
        if let Some(h) = self.forwarder.take() {
            let t0 = Instant::now();
            while !h.is_finished() && t0.elapsed() < LOG_DRAIN {
                std::thread::sleep(Duration::from_millis(5));
            }
            if h.is_finished() {
                let _ = h.join();
            } else {
                tracing::warn!(
                    "{}: its log is still open {LOG_DRAIN:?} after it exited; not waiting for it",
                    self.name
                );
            }
        }
    }

    /// The name its log lines carry.
    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    pub(crate) fn error_line(&self) -> String {
        let l = self.last_line.lock().expect("not poisoned").clone();
        l.strip_prefix("error: ").unwrap_or(&l).to_string()
    }
}

fn default_out(cfg: &Config) -> PathBuf {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    PathBuf::from("runs").join(format!("{}-{}-s{}-{t}", cfg.task, cfg.algo, cfg.seed))
}

fn new_run_id(cfg: &Config) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    format!("{}-{}-{:08x}", cfg.task, std::process::id(), nanos)
}

/// Creates the run directory (owner-only) and writes the resolved config and run id.
fn prepare_run_dir(dir: &Path, cfg: &Config, run_id: &str) -> Result<()> {
    if dir.join(SUMMARY_FILE).exists() || dir.join(CONFIG_FILE).exists() {
        bail!(
            "{} already holds a run (choose another --out)",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
        .with_context(|| format!("{}", dir.display()))?;
    std::fs::write(dir.join(CONFIG_FILE), cfg.to_toml())
        .with_context(|| format!("writing {}", dir.join(CONFIG_FILE).display()))?;
    std::fs::write(dir.join(RUN_ID_FILE), format!("{run_id}\n"))
        .with_context(|| format!("writing {}", dir.join(RUN_ID_FILE).display()))?;
    Ok(())
}

/// `dail train`.
pub fn train(a: TrainArgs) -> Result<()> {
    let cfg = resolve_config(&a)?;
    if a.dry_run {
        print!("{}", cfg.to_toml());
        return Ok(());
    }
    if a.serial && !cfg.transport.listen.is_empty() {
        bail!("--serial runs every actor in this process: it takes no --listen");
    }
    let dir = a.out.clone().unwrap_or_else(|| default_out(&cfg));
    let run_id = new_run_id(&cfg);
    prepare_run_dir(&dir, &cfg, &run_id)?;
    if a.serial {
        if !a.quiet {
            eprint(&format!(
                "dail: training {} with {} on {} in-process actor(s), seed {} (serial) -> {}",
                cfg.task,
                cfg.algo,
                cfg.actors,
                cfg.seed,
                dir.display()
            ));
        }
        let mut progress = Progress::new(&dir, cfg.run.total_env_steps, a.quiet);
        let summary = crate::serial::run(cfg, &dir, &run_id, false, &mut progress)?;
        progress.finish();
        print_summary(&summary, a.quiet)?;
        return Ok(());
    }
    let banner = format!(
        "dail: training {} with {} on {} actor(s), seed {} -> {}",
        cfg.task,
        cfg.algo,
        cfg.actors,
        cfg.seed,
        dir.display()
    );
    let local = a.local_actors.unwrap_or(cfg.actors);
    supervise(&cfg, &dir, false, &banner, a.quiet, local)
}

/// `dail resume --run DIR [--actors M]`: continues from the newest valid checkpoint, with the
/// same or another actor count, under a fresh run id (so nothing of the old processes can
/// reach the new ones).
pub fn resume(a: ResumeArgs) -> Result<()> {
    let (mut cfg, _) = crate::run_dir::load_run(&a.run)?;
    if let Some(n) = a.actors {
        cfg.actors = n;
    }
    if let Some(n) = a.total_steps {
        cfg.run.total_env_steps = n;
    }
    cfg.validate()?;
    let newest = dail_common::checkpoint::list(&a.run.join(CHECKPOINT_DIR))?;
    if newest.is_empty() {
        bail!("{} has no checkpoint to resume from", a.run.display());
    }
    let run_id = new_run_id(&cfg);
    std::fs::write(a.run.join(CONFIG_FILE), cfg.to_toml())
        .with_context(|| format!("writing {}", a.run.join(CONFIG_FILE).display()))?;
    std::fs::write(a.run.join(RUN_ID_FILE), format!("{run_id}\n"))
        .with_context(|| format!("writing {}", a.run.join(RUN_ID_FILE).display()))?;
    let _ = std::fs::remove_file(a.run.join(SUMMARY_FILE));
    let banner = format!(
        "dail: resuming {} {} seed {} on {} actor(s) in {}",
        cfg.task,
        cfg.algo,
        cfg.seed,
        cfg.actors,
        a.run.display()
    );
    if a.serial {
        if !a.quiet {
            eprint(&format!("{banner} (serial)"));
        }
        let mut progress = Progress::new(&a.run, cfg.run.total_env_steps, a.quiet);
        let summary = crate::serial::run(cfg, &a.run, &run_id, true, &mut progress)?;
        progress.finish();
        return print_summary(&summary, a.quiet);
    }
    supervise(&cfg, &a.run, true, &banner, a.quiet, cfg.actors)
}

/// Starts the learner (resuming if asked), the bridge to other hosts (`transport.listen`) and
/// `local_actors` actors of a prepared run directory and supervises them to the end.
fn supervise(
    cfg: &Config,
    dir: &Path,
    resume: bool,
    banner: &str,
    quiet: bool,
    local_actors: usize,
) -> Result<()> {
    let listen = !cfg.transport.listen.is_empty();
    if listen {
        crate::bridge_role::require_link()?;
    }
    let interrupted = interrupt_flag()?;
    let dir_s = dir.display().to_string();
    let banner = (!quiet).then_some(banner);
    let mut learner = start_learner(dir, resume, &interrupted, banner, quiet)?;
    let mut bridge = if listen {
        let b = crate::remote_actors::start_bridge(dir, quiet);
        let b = match b {
            Ok(b) => b,
            Err(e) => {
                learner.signal(libc::SIGTERM);
                learner.wait_for_exit(EXIT_GRACE);
                return Err(e);
            }
        };
        let run_id = std::fs::read_to_string(dir.join(RUN_ID_FILE)).unwrap_or_default();
        eprint(&format!(
            "dail: serving actor hosts on {}; on each, run:\n  dail actors --connect {} --run-id {} --actors N",
            cfg.transport.listen,
            cfg.transport.listen.replace("0.0.0.0", "<this host>"),
            run_id.trim()
        ));
        Some(b)
    } else {
        None
    };
    let mut bridge_restarts = 0u32;
    let mut progress = Progress::new(dir, cfg.run.total_env_steps, quiet);
    let spawn_actor = |i: usize| {
        let id = i.to_string();
        let a = ChildProc::spawn(
            &format!("actor {i}"),
            &["actor", "--run", &dir_s, "--id", &id],
            quiet,
        )?;
        a.go_live();
        Ok::<_, anyhow::Error>(a)
    };
    let mut actors = (0..local_actors)
        .map(spawn_actor)
        .collect::<Result<Vec<_>>>()?;
    let sup = &cfg.supervision;
    let mut learner_restarts = 0u32;
    let mut summary_seen: Option<Instant> = None;
    let mut actor_restarts = vec![0u32; local_actors];
    let stop_bridge = |bridge: &mut Option<ChildProc>| {
        if let Some(b) = bridge.as_mut() {
            b.signal(libc::SIGTERM);
            b.wait_for_exit(EXIT_GRACE);
        }
    };

    // Supervise until the learner ends or something fails beyond repair.
    let outcome: Result<()> = loop {
        progress.poll();
        if interrupted.load(Ordering::SeqCst) {
            // The terminal's SIGINT reached every child too; make sure the learner finishes.
            learner.signal(libc::SIGINT);
            let status = learner.wait_for_exit(EXIT_GRACE);
            stop_all(&mut actors);
            stop_bridge(&mut bridge);
            break Err(anyhow!(
                "interrupted (learner {status}); partial results in {dir_s}"
            ));
        }
        let ended = match learner.try_wait()? {
            Some(status) => Some(status),
            None => overdue_teardown(dir, &mut summary_seen, &mut learner),
        };
        if let Some(status) = ended {
            learner.join();
            if status.success() {
                for a in &mut actors {
                    let s = a.wait_for_exit(EXIT_GRACE);
                    if !s.success() {
                        tracing::warn!("{} exited ({s}): {}", a.name, a.error_line());
                    }
                }
                // The learner's shutdown still has to cross to the other hosts: the bridge
                // drains what is in flight before it exits.
                stop_bridge(&mut bridge);
                break Ok(());
            }
            if learner_restarts >= sup.learner_restarts {
                stop_all(&mut actors);
                stop_bridge(&mut bridge);
                break Err(anyhow!(
                    "learner exited ({status}): {}{}",
                    learner.error_line(),
                    if sup.learner_restarts > 0 {
                        format!(" (after {learner_restarts} restarts)")
                    } else {
                        String::new()
                    }
                ));
            }
            learner_restarts += 1;
            let wait = backoff(sup.backoff_ms, learner_restarts);
            let has_ckpt = !dail_common::checkpoint::list(&dir.join(CHECKPOINT_DIR))?.is_empty();
            eprint(&format!(
                "dail: learner died ({status}); restart {learner_restarts}/{} in {wait:?} {}",
                sup.learner_restarts,
                if has_ckpt {
                    "from the newest valid checkpoint"
                } else {
                    "from scratch (no checkpoint yet)"
                }
            ));
            std::thread::sleep(wait);
            // A restart killed while it starts (a signal, not an error of its own) is one more
            // death to restart from; an error at start-up is final.
            learner = loop {
                match start_learner(dir, has_ckpt, &interrupted, None, quiet) {
                    Ok(l) => break l,
                    Err(e)
                        if e.downcast_ref::<KilledAtStartUp>().is_some()
                            && learner_restarts < sup.learner_restarts =>
                    {
                        learner_restarts += 1;
                        let wait = backoff(sup.backoff_ms, learner_restarts);
                        eprint(&format!(
                            "dail: {e}; restart {learner_restarts}/{} in {wait:?}",
                            sup.learner_restarts
                        ));
                        std::thread::sleep(wait);
                    }
                    Err(e) => {
                        stop_all(&mut actors);
                        stop_bridge(&mut bridge);
                        return Err(e);
                    }
                }
            };
            continue;
        }
        if let Some(b) = bridge.as_mut() {
            if let Some(status) = b.try_wait()? {
                b.join();
                if bridge_restarts >= sup.actor_restarts {
                    let msg = format!("bridge exited ({status}): {}", b.error_line());
                    learner.signal(libc::SIGTERM);
                    learner.wait_for_exit(EXIT_GRACE);
                    stop_all(&mut actors);
                    return Err(anyhow!(msg));
                }
                bridge_restarts += 1;
                let wait = backoff(sup.backoff_ms, bridge_restarts);
                eprint(&format!(
                    "dail: bridge died ({status}); restart {bridge_restarts}/{} in {wait:?}",
                    sup.actor_restarts
                ));
                std::thread::sleep(wait);
                *b = crate::remote_actors::start_bridge(dir, quiet)?;
            }
        }
        if let Some(n) = read_scale_request(dir)? {
            if n != actors.len() {
                eprint(&format!(
                    "dail: scaling from {} to {n} actor(s)",
                    actors.len()
                ));
                while actors.len() > n {
                    let mut a = actors.pop().expect("non-empty");
                    a.signal(libc::SIGTERM);
                    a.wait_for_exit(EXIT_GRACE);
                }
                actor_restarts.truncate(actors.len());
                while actors.len() < n {
                    actors.push(spawn_actor(actors.len())?);
                    actor_restarts.push(0);
                }
            }
        }
        for (i, a) in actors.iter_mut().enumerate() {
            let Some(s) = a.try_wait()? else { continue };
            a.join();
            if s.success() {
                continue;
            }
            if actor_restarts[i] >= sup.actor_restarts {
                let msg = format!("{} exited ({s}): {}", a.name, a.error_line());
                learner.signal(libc::SIGTERM);
                learner.wait_for_exit(EXIT_GRACE);
                stop_all(&mut actors);
                stop_bridge(&mut bridge);
                return Err(anyhow!(msg));
            }
            actor_restarts[i] += 1;
            let wait = backoff(sup.backoff_ms, actor_restarts[i]);
            eprint(&format!(
                "dail: {} died ({s}); respawn {}/{} in {wait:?}",
                a.name, actor_restarts[i], sup.actor_restarts
            ));
            std::thread::sleep(wait);
            *a = spawn_actor(i)?;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let _ = std::fs::remove_file(dir.join(READY_FILE));
    progress.finish();
    outcome?;
    let summary: Summary = read_json(&dir.join(SUMMARY_FILE))?;
    print_summary(&summary, quiet)
}

/// A learner that wrote its summary (its last act) more than [`EXIT_GRACE`] ago and is still
/// running is stuck in its teardown: it is stopped, and the run counts as finished (exit status
/// 0), with a warning. `seen`: when this supervisor first saw the summary.
fn overdue_teardown(
    dir: &Path,
    seen: &mut Option<Instant>,
    learner: &mut ChildProc,
) -> Option<ExitStatus> {
    if seen.is_none() && dir.join(SUMMARY_FILE).exists() {
        *seen = Some(Instant::now());
    }
    if seen.is_some_and(|t| t.elapsed() > EXIT_GRACE) {
        tracing::warn!(
            "the learner wrote its summary {EXIT_GRACE:?} ago and has not exited: stopping it"
        );
        let _ = learner.wait_for_exit(Duration::ZERO);
        return Some(std::os::unix::process::ExitStatusExt::from_raw(0));
    }
    None
}

/// File through which `dail scale` asks a running supervisor for another actor count.
pub const SCALE_FILE: &str = "actors.request";

/// Reads (and consumes) a pending scale request.
fn read_scale_request(dir: &Path) -> Result<Option<usize>> {
    let path = dir.join(SCALE_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(anyhow!("{}: {e}", path.display())),
    };
    let _ = std::fs::remove_file(&path);
    match text.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(Some(n)),
        _ => {
            tracing::warn!(
                "{}: ignoring scale request '{}'",
                path.display(),
                text.trim()
            );
            Ok(None)
        }
    }
}

/// `dail scale --run DIR --actors M`: asks the supervisor of a running training to make actors
/// join or leave; the learner adapts its quota to the live actors without restarting.
pub fn scale(a: ScaleArgs) -> Result<()> {
    let (cfg, _) = crate::run_dir::load_run(&a.run)?;
    if a.actors == 0 || a.actors > cfg.transport.max_actors {
        bail!(
            "--actors must lie in 1..={} (transport.max_actors of this run)",
            cfg.transport.max_actors
        );
    }
    if !a.run.join(READY_FILE).exists() {
        bail!(
            "{} is not training right now (no running learner)",
            a.run.display()
        );
    }
    let path = a.run.join(SCALE_FILE);
    dail_common::atomic_write::write_atomic(&path, format!("{}\n", a.actors).as_bytes())
        .with_context(|| path.display().to_string())?;
    eprintln!(
        "dail: asked {} to run {} actor(s)",
        a.run.display(),
        a.actors
    );
    Ok(())
}

/// Exponential backoff: `base · 2^(n−1)`, at most 8 s.
pub(crate) fn backoff(base_ms: u64, n: u32) -> Duration {
    Duration::from_millis(base_ms.saturating_mul(1 << (n.min(16) - 1)).min(8_000))
}

pub(crate) fn stop_all(children: &mut [ChildProc]) {
    for c in children.iter() {
        c.signal(libc::SIGTERM);
    }
    for c in children.iter_mut() {
        c.wait_for_exit(EXIT_GRACE);
    }
}

/// A learner killed by a signal before it was ready (not a failure of its own).
#[derive(Debug)]
struct KilledAtStartUp(std::process::ExitStatus);

impl std::fmt::Display for KilledAtStartUp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "learner killed ({}) during start-up", self.0)
    }
}

impl std::error::Error for KilledAtStartUp {}

/// Starts the learner and waits until its services exist (start-up failures are final: a
/// learner that cannot start will not start on a retry either; a learner killed by a signal
/// meanwhile is [`KilledAtStartUp`], which a restart may retry).
fn start_learner(
    dir: &Path,
    resume: bool,
    interrupted: &AtomicBool,
    banner: Option<&str>,
    quiet: bool,
) -> Result<ChildProc> {
    let dir_s = dir.display().to_string();
    let mut args = vec!["learner", "--run", dir_s.as_str()];
    if resume {
        args.push("--resume");
    }
    let _ = std::fs::remove_file(dir.join(READY_FILE));
    let mut learner = ChildProc::spawn("learner", &args, quiet)?;
    let t0 = Instant::now();
    while !dir.join(READY_FILE).exists() {
        if let Some(status) = learner.try_wait()? {
            learner.join();
            if std::os::unix::process::ExitStatusExt::signal(&status).is_some() {
                return Err(KilledAtStartUp(status).into());
            }
            bail!(
                "learner exited ({status}) during start-up: {}",
                learner.error_line()
            );
        }
        if t0.elapsed() > LEARNER_START_TIMEOUT || interrupted.load(Ordering::SeqCst) {
            learner.signal(libc::SIGTERM);
            learner.wait_for_exit(EXIT_GRACE);
            bail!("learner did not start within {LEARNER_START_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    if let Some(b) = banner {
        eprint(b);
    }
    learner.go_live();
    Ok(learner)
}

/// The summary as JSON on stdout and (unless `quiet`) in words on stderr.
fn print_summary(summary: &Summary, quiet: bool) -> Result<()> {
    println!("{}", serde_json::to_string(summary)?);
    if quiet {
        return Ok(());
    }
    eprint(&format!(
        "dail: {} {} seed {}: eval {:.2} ± {:.2}{} over {} episodes after {} env steps in {:.1} s",
        summary.task,
        summary.algo,
        summary.seed,
        summary.eval_mean,
        summary.eval_std,
        summary
            .eval_success_rate
            .map_or(String::new(), |s| format!(", success {:.0} %", 100.0 * s)),
        summary.eval_episodes,
        summary.env_steps_trained,
        summary.wall_seconds
    ));
    if let Some(line) = crate::report::reference_line(&summary.task, summary.eval_mean) {
        eprint(&format!("dail: {line}"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Empty demo paths take the expert's files, or with `[demos] wrong_expert` the random
    /// policy's, by domain; a path the user gave stays (made absolute).
    /// A child that exits while another process still holds its stderr open (here its own
    /// background `sleep`) does not hold up `join` beyond the log's drain time; its lines up
    /// to then are kept. (Before: `join` waited for the pipe's end, i.e. for the `sleep`.)
    #[test]
    fn join_does_not_wait_for_a_log_held_open_by_another_process() {
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "echo last words >&2; sleep 121 >&2 & exit 0"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = ChildProc::start("held", cmd).unwrap();
        child.go_live();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let status = child.wait_for_exit(Duration::from_secs(60));
            tx.send((status, child.error_line())).unwrap();
        });
        // Watchdog: well past LOG_DRAIN, far short of the sleep.
        let (status, line) = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("join waited for the held-open log");
        assert!(status.success());
        assert_eq!(line, "last words");
        let _ = Command::new("pkill").args(["-xf", "sleep 121"]).status();
    }

    #[test]
    fn wrong_expert_takes_the_random_episodes_of_each_domain() {
        let cwd = std::env::current_dir().unwrap();
        let mut cfg = Config::for_task_algo("dmc-pendulum-cartpole", "dail-gan").unwrap();
        resolve_demo_paths(&mut cfg).unwrap();
        assert_eq!(
            cfg.demos.expert,
            cwd.join("demos/dmc-pendulum.npz").display().to_string()
        );
        assert_eq!(
            cfg.demos.learner,
            cwd.join("demos/dmc-cartpole.npz").display().to_string()
        );
        let mut cfg = Config::for_task_algo("dmc-pendulum-cartpole", "dail-gan").unwrap();
        cfg.demos.wrong_expert = true;
        cfg.demos.learner = "mine.npz".into();
        resolve_demo_paths(&mut cfg).unwrap();
        assert_eq!(
            cfg.demos.expert,
            cwd.join("demos/dmc-pendulum-random.npz")
                .display()
                .to_string()
        );
        assert_eq!(
            cfg.demos.learner,
            cwd.join("mine.npz").display().to_string()
        );
        assert_eq!(
            cfg.dail_gan_tp.non_expert, "",
            "not read by dail-gan: left alone"
        );
    }

    /// Third-person DAIL-GAN's non-expert episodes default to the expert env's random-policy
    /// file; a path the user gave stays (made absolute).
    #[test]
    fn the_third_person_non_expert_episodes_default_to_the_random_policy() {
        let cwd = std::env::current_dir().unwrap();
        let mut cfg = Config::for_task_algo("pendulum-cartpole", "dail-gan-tp").unwrap();
        resolve_demo_paths(&mut cfg).unwrap();
        assert_eq!(
            cfg.demos.expert,
            cwd.join("demos/pendulum.npz").display().to_string()
        );
        assert_eq!(
            cfg.dail_gan_tp.non_expert,
            cwd.join("demos/pendulum-random.npz").display().to_string()
        );
        let mut cfg = Config::for_task_algo("door", "dail-gan-tp").unwrap();
        cfg.dail_gan_tp.non_expert = "mine.npz".into();
        resolve_demo_paths(&mut cfg).unwrap();
        assert_eq!(
            cfg.dail_gan_tp.non_expert,
            cwd.join("mine.npz").display().to_string()
        );
        let mut cfg = Config::for_task_algo("door", "dail-gan-tp").unwrap();
        resolve_demo_paths(&mut cfg).unwrap();
        assert_eq!(
            cfg.dail_gan_tp.non_expert,
            cwd.join("third_party/demos/door-random.npz")
                .display()
                .to_string()
        );
    }
}
