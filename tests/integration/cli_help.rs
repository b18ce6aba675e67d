//! The command line a new user meets: `--help` with examples for every subcommand, and the
//! documented config files in `configs/` that match what this build prints.

use std::path::PathBuf;
use std::time::Duration;

use dail_tests::{run_dail, scratch, show};

/// The subcommands `dail --help` lists (without `help`).
fn subcommands() -> Vec<String> {
    let out = run_dail(&["--help"], Duration::from_secs(30));
    assert!(out.status.success(), "{}", show(&out));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let list: Vec<String> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect();
    assert!(list.len() >= 10, "{text}");
    list
}

#[test]
fn every_subcommand_has_help_with_an_example() {
    let mut cmds: Vec<Vec<String>> = subcommands().into_iter().map(|c| vec![c]).collect();
    cmds.push(vec!["env".into(), "replay".into()]);
    for c in cmds {
        let mut args: Vec<&str> = c.iter().map(String::as_str).collect();
        args.push("--help");
        let out = run_dail(&args, Duration::from_secs(30));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "dail {}: {}", c.join(" "), show(&out));
        assert!(
            text.contains("Example"),
            "`dail {} --help` has no example:\n{text}",
            c.join(" ")
        );
    }
}

fn configs_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

/// `configs/` is exactly what `dail config --all` writes now: a changed default, a new key or a
/// new task shows here first.
#[test]
fn configs_match_this_build() {
    let dir = scratch("configs");
    let out = run_dail(
        &["config", "--all", dir.to_str().unwrap()],
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "{}", show(&out));
    let names = |d: &PathBuf| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap_or_else(|e| panic!("{}: {e}", d.display()))
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .filter(|n| n.ends_with(".toml"))
            .collect();
        v.sort();
        v
    };
    let want = names(&dir);
    assert_eq!(
        names(&configs_dir()),
        want,
        "configs/ lists other tasks than this build: run scripts/gen_configs.sh"
    );
    for n in &want {
        let got = std::fs::read_to_string(configs_dir().join(n)).unwrap();
        let now = std::fs::read_to_string(dir.join(n)).unwrap();
        assert!(
            got == now,
            "configs/{n} differs from `dail config` (defaults or docs changed): run scripts/gen_configs.sh"
        );
    }
}

/// Every file of `configs/` loads with `dail train --config` (checked with `--dry-run`, which
/// resolves and prints the config without training).
#[test]
fn every_config_file_loads() {
    for e in std::fs::read_dir(configs_dir()).unwrap() {
        let path = e.unwrap().path();
        let task = path.file_stem().unwrap().to_string_lossy().to_string();
        let out = run_dail(
            &["train", "--config", path.to_str().unwrap(), "--dry-run"],
            Duration::from_secs(30),
        );
        assert!(out.status.success(), "{}: {}", path.display(), show(&out));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains(&format!("task = \"{task}\"")),
            "{}: {text}",
            path.display()
        );
    }
}

/// `examples/gwil-fused.toml`, the README's first command's config, resolves to GWIL with
/// fused GW on the task's link angles.
#[test]
fn the_readme_example_config_resolves_to_fused_gwil() {
    let path = configs_dir().join("../examples/gwil-fused.toml");
    let out = run_dail(
        &[
            "train",
            "--task",
            "dmc-pendulum-acrobot",
            "--config",
            path.to_str().unwrap(),
            "--dry-run",
        ],
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "{}", show(&out));
    let cfg: toml::Value = toml::from_str(&String::from_utf8_lossy(&out.stdout)).unwrap();
    assert_eq!(cfg["algo"].as_str(), Some("gwil"));
    assert_eq!(cfg["gwil"]["fused_alpha"].as_float(), Some(0.5));
    let coords = |k: &str| -> Vec<i64> {
        cfg["gwil"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_integer().unwrap())
            .collect()
    };
    assert_eq!(coords("fused_expert_coords"), vec![0, 1, 0, 1]);
    assert_eq!(coords("fused_learner_coords"), vec![2, 0, 3, 1]);
}
