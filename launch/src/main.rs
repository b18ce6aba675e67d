//! `dail`: the command-line entry point. It parses arguments, resolves the run configuration
//! and starts the learner and actor processes (itself, re-executed in a hidden role).

mod bench;
mod cli;
mod report;
mod roles;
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
    init_logging();
    let result = match cli.command {
        Command::Train(a) => supervisor::train(a),
        Command::Resume(a) => supervisor::resume(a),
        Command::Scale(a) => supervisor::scale(a),
        Command::Eval(a) => roles::eval(a),
        Command::Demos(a) => roles::demos(a),
        Command::Report(a) => report::report(a),
        Command::Env {
            command: EnvCommand::Replay(a),
        } => roles::replay(a),
        Command::Bench(a) => bench::bench(a),
        Command::BenchPublisher(a) => bench::publisher(a),
        Command::Learner(a) => roles::learner(a),
        Command::Actor(a) => roles::actor(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}

fn init_logging() {
    use tracing_subscriber::EnvFilter;
    // MuJoCo's messages arrive through the log crate, target `mujoco`; its info messages (model
    // compile times) are noise here, its warnings are not.
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,mujoco=warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .without_time()
        .try_init();
    // iceoryx2 logs through its own logger; keep it to real problems.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}
