//! `dail`: the command-line entry point. It parses arguments, resolves the run configuration
//! and starts the learner and actor processes (itself, re-executed in a hidden role).

mod act;
mod bench;
mod bench_ceiling;
mod bench_learner;
mod bench_link;
mod bridge_role;
mod cli;
mod configs;
mod demos_cmd;
mod env_replay_cmd;
mod eval_cmd;
mod hidden_roles;
mod margin;
mod plot;
mod progress;
mod remote_actors;
mod report;
mod run_dir;
mod scaling;
mod serial;
mod supervisor;

use std::process::ExitCode;

use clap::Parser;

use crate::cli::{Cli, Command, EnvCommand};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion)
                || matches!(
                    e.kind(),
                    ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
                )
            {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            // One line: clap's first line names the problem; the usage follows in --help.
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            eprintln!("{first} (see `dail --help`)");
            return ExitCode::from(2);
        }
    };
    let quiet = match &cli.command {
        Command::Train(a) => a.quiet,
        Command::Resume(a) => a.quiet,
        Command::Actors(a) => a.quiet,
        _ => false,
    };
    init_logging(quiet);
    let result = match cli.command {
        Command::Train(a) => supervisor::train(a),
        Command::Resume(a) => supervisor::resume(a),
        Command::Scale(a) => supervisor::scale(a),
        Command::Eval(a) => eval_cmd::eval(a),
        Command::Act(a) => act::act(a),
        Command::Plot(a) => plot::plot(a),
        Command::Render(a) => plot::frames(a),
        Command::Config(a) => configs::config(a),
        Command::Demos(a) => demos_cmd::demos(a),
        Command::Report(a) => report::report(a),
        Command::Env {
            command: EnvCommand::Replay(a),
        } => env_replay_cmd::replay(a),
        Command::Bench(a) => bench::bench(a),
        Command::Actors(a) => remote_actors::actors(a),
        Command::Bridge(a) => bridge_role::bridge(a),
        Command::BenchPublisher(a) => bench::publisher(a),
        Command::Learner(a) => hidden_roles::learner(a),
        Command::Actor(a) => hidden_roles::actor(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes (anyhow's chain: context, then each `source`) as one line,
/// `outer: cause: root cause`, each part kept to one line (TOML errors quote the file over
/// several).
fn error_line(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| dail_common::config::one_line(&c.to_string()))
        .collect::<Vec<_>>()
        .join(": ")
}

/// Logging through `tracing`, filtered by `RUST_LOG` (default `info`, `warn` with `--quiet`),
/// printed above the progress bar when one is drawn; colours only on a terminal.
///
/// iceoryx2 logs through its own logger: it is kept to errors (which also silences its
/// "No config file was loaded" warning: the defaults are what `dail` wants, every service
/// setting it needs is set by `transport::open_services`), unless `RUST_LOG` names it, as in
/// `RUST_LOG=info,iceoryx2=debug`.
fn init_logging(quiet: bool) {
    use std::io::IsTerminal;
    use tracing_subscriber::EnvFilter;
    // MuJoCo's messages arrive through the log crate, target `mujoco`; its info messages (model
    // compile times) are noise here, its warnings are not.
    // Zenoh (the bridge between hosts) reports every session event at info.
    // Its peer routing warns at every session start that gossip (scouting) is off, as the
    // bridge sets it.
    let default = if quiet {
        "warn,zenoh::net::routing::hat=error"
    } else {
        "info,mujoco=warn,zenoh=warn,zenoh_transport=warn,zenoh_link_tcp=warn,zenoh::net::routing::hat=error"
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(progress::Stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .without_time()
        .try_init();
    iceoryx2::prelude::set_log_level(iceoryx2_level(std::env::var("RUST_LOG").ok().as_deref()));
}

/// iceoryx2's log level: the last `iceoryx2=LEVEL` directive of `RUST_LOG`, else errors only.
fn iceoryx2_level(rust_log: Option<&str>) -> iceoryx2::prelude::LogLevel {
    use iceoryx2::prelude::LogLevel;
    let named = rust_log
        .unwrap_or("")
        .split(',')
        .filter_map(|d| d.trim().strip_prefix("iceoryx2="))
        .next_back();
    match named.map(str::to_ascii_lowercase).as_deref() {
        Some("trace") => LogLevel::Trace,
        Some("debug") => LogLevel::Debug,
        Some("info") => LogLevel::Info,
        Some("warn") => LogLevel::Warn,
        Some("off") => LogLevel::Fatal,
        _ => LogLevel::Error,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::LogLevel;

    #[test]
    fn an_error_prints_with_its_sources_on_one_line() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let e = anyhow::Error::new(dail_common::CommonError::Io {
            path: "x.toml".into(),
            source: io,
        })
        .context("loading the config");
        assert_eq!(error_line(&e), "loading the config: x.toml: gone");
        let toml = dail_common::config::Config::from_toml_str(
            "[trpo]\nmax_kll = 1\n",
            "c.toml",
            "cartpole",
        )
        .unwrap_err();
        let line = error_line(&anyhow::Error::new(toml));
        assert!(
            line.starts_with("c.toml: ") && line.contains("max_kll"),
            "{line}"
        );
        assert!(!line.contains('\n'), "{line}");
    }

    #[test]
    fn iceoryx2_logs_errors_unless_rust_log_names_it() {
        assert_eq!(iceoryx2_level(None), LogLevel::Error);
        assert_eq!(iceoryx2_level(Some("debug")), LogLevel::Error);
        assert_eq!(iceoryx2_level(Some("info,iceoryx2=debug")), LogLevel::Debug);
        assert_eq!(iceoryx2_level(Some("iceoryx2=warn")), LogLevel::Warn);
    }
}
