//! ARCHITECTURE.md's claims that the tree can check: every Rust source file has an entry in the
//! code map (and every entry names a file that exists), and the learner does not depend on the
//! actor crate.
//!
//! How the code map names a file: under a `### `DIR`…` heading (`DIR` a workspace member or
//! the folder of a build script, relative to the repository root), a list item that starts with
//! the file's path in backticks: relative to `DIR/src/` for a file there (`- `env/adroit/door.rs`
//! — …`), relative to `DIR` for any other (`- `tests/no_alloc.rs` — …`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The repository root (the parent of this crate).
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn manifest(path: &Path) -> toml::Table {
    read(path)
        .parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The folders whose sources the code map must cover, relative to the root: the workspace
/// members (the root `Cargo.toml`) and the folders of the build scripts they name.
fn source_dirs() -> BTreeSet<String> {
    let root = root();
    let ws = manifest(&root.join("Cargo.toml"));
    let members = ws["workspace"]["members"]
        .as_array()
        .expect("[workspace] members is an array");
    let mut dirs = BTreeSet::new();
    for m in members {
        let m = m.as_str().expect("a member is a string");
        dirs.insert(m.to_string());
        let krate = manifest(&root.join(m).join("Cargo.toml"));
        if let Some(build) = krate["package"].get("build").and_then(|b| b.as_str()) {
            let script = root.join(m).join(build);
            let dir = script.parent().expect("a build script has a folder");
            let dir =
                std::fs::canonicalize(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
            let rel = dir
                .strip_prefix(std::fs::canonicalize(&root).expect("root"))
                .unwrap_or_else(|_| {
                    panic!("{m}: build script {build} lies outside the repository")
                });
            dirs.insert(rel.to_string_lossy().into_owned());
        }
    }
    dirs
}

/// Every `.rs` file under `dir` (hidden folders and `target/` skipped).
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for e in entries {
        let path = e.expect("directory entry").path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let name = name.unwrap_or_default();
        if path.is_dir() {
            if !name.starts_with('.') && name != "target" {
                rust_files(&path, out);
            }
        } else if name.ends_with(".rs") {
            out.push(path);
        }
    }
}

/// The sources of each folder of [`source_dirs`], keyed by folder, each as the code map writes
/// it (see the module docs). Panics if two files would be written the same way.
fn sources() -> BTreeMap<String, BTreeSet<String>> {
    let root = root();
    let mut all = BTreeMap::new();
    for dir in source_dirs() {
        let base = root.join(&dir);
        let mut files = Vec::new();
        rust_files(&base, &mut files);
        let mut names = BTreeSet::new();
        for f in files {
            let rel = f.strip_prefix(&base).expect("under its folder");
            let name = rel.strip_prefix("src").unwrap_or(rel);
            let name = name.to_string_lossy().replace('\\', "/");
            assert!(
                names.insert(name.clone()),
                "{dir}: two files are both `{name}` in the code map's notation"
            );
        }
        all.insert(dir, names);
    }
    all
}

/// The code map of an ARCHITECTURE.md text: for each `### `DIR`` heading of its `## Code map`
/// section, the `.rs` paths its list items start with.
fn code_map(text: &str) -> BTreeMap<String, BTreeSet<String>> {
    let section = text
        .split("\n## ")
        .find(|s| s.starts_with("Code map"))
        .expect("ARCHITECTURE.md has a `## Code map` section");
    let first_code = |s: &str| s.split('`').nth(1).map(str::to_string);
    let mut map: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in section.lines() {
        if let Some(h) = line.strip_prefix("### ") {
            let dir = first_code(h).unwrap_or_else(|| panic!("heading without a `folder`: {line}"));
            map.entry(dir.clone()).or_default();
            current = Some(dir);
        } else if let Some(item) = line.strip_prefix("- ") {
            let (Some(dir), Some(path)) = (&current, first_code(item)) else {
                continue;
            };
            if item.starts_with('`') && path.ends_with(".rs") {
                map.get_mut(dir).expect("heading seen").insert(path);
            }
        }
    }
    map
}

/// What is wrong between the sources and a code map, one line each.
fn mismatches(
    sources: &BTreeMap<String, BTreeSet<String>>,
    map: &BTreeMap<String, BTreeSet<String>>,
) -> Vec<String> {
    let mut bad = Vec::new();
    let empty = BTreeSet::new();
    for (dir, files) in sources {
        let named = map.get(dir).unwrap_or(&empty);
        for f in files.difference(named) {
            let on_disk = if root().join(dir).join("src").join(f).is_file() {
                format!("{dir}/src/{f}")
            } else {
                format!("{dir}/{f}")
            };
            bad.push(format!(
                "{on_disk} is missing from the code map: add `- `{f}` — …` under ### `{dir}`"
            ));
        }
    }
    for (dir, named) in map {
        let files = sources.get(dir).unwrap_or(&empty);
        for f in named.difference(files) {
            bad.push(format!(
                "the code map's ### `{dir}` names `{f}`, which is not a source file there"
            ));
        }
    }
    bad
}

fn architecture_md() -> String {
    read(&root().join("ARCHITECTURE.md"))
}

#[test]
fn code_map_names_every_source_file() {
    let sources = sources();
    for dir in [
        "common",
        "actor",
        "learner",
        "launch",
        "tests",
        "build-support",
    ] {
        assert!(
            sources.get(dir).is_some_and(|f| !f.is_empty()),
            "no sources found in {dir}/: {sources:?}"
        );
    }
    let bad = mismatches(&sources, &code_map(&architecture_md()));
    assert!(bad.is_empty(), "ARCHITECTURE.md:\n{}", bad.join("\n"));
}

/// The check above catches a dropped entry and a stale one (so it cannot pass vacuously).
#[test]
fn code_map_check_names_a_missing_and_a_stale_entry() {
    let text = architecture_md();
    let sources = sources();
    let entry = "- `env/adroit/door.rs`";
    assert!(text.contains(entry), "the code map has no line `{entry}`");
    let dropped = text.replace(entry, "- door");
    let bad = mismatches(&sources, &code_map(&dropped));
    assert_eq!(
        bad,
        vec![
            "actor/src/env/adroit/door.rs is missing from the code map: add \
             `- `env/adroit/door.rs` — …` under ### `actor`"
                .to_string()
        ]
    );
    let stale = text.replace(entry, "- `env/adroit/gone.rs` — x\n- `env/adroit/door.rs`");
    let bad = mismatches(&sources, &code_map(&stale));
    assert_eq!(
        bad,
        vec![
            "the code map's ### `actor` names `env/adroit/gone.rs`, which is not a source file there"
                .to_string()
        ]
    );
}

/// The packages a manifest depends on (normal, dev, build, and per-target), each with the
/// table it is listed in; a renamed dependency counts under its `package`, a `workspace = true`
/// one under the workspace's entry.
fn dependencies(m: &toml::Table, ws: &toml::Table) -> Vec<(String, String)> {
    let kinds = ["dependencies", "dev-dependencies", "build-dependencies"];
    let mut tables: Vec<(String, &toml::Table)> = Vec::new();
    for k in kinds {
        if let Some(t) = m.get(k).and_then(|t| t.as_table()) {
            tables.push((k.to_string(), t));
        }
    }
    if let Some(targets) = m.get("target").and_then(|t| t.as_table()) {
        for (cfg, t) in targets {
            for k in kinds {
                if let Some(t) = t.get(k).and_then(|t| t.as_table()) {
                    tables.push((format!("target.{cfg}.{k}"), t));
                }
            }
        }
    }
    let ws_deps = ws["workspace"]
        .get("dependencies")
        .and_then(|d| d.as_table());
    let mut out = Vec::new();
    for (table, deps) in tables {
        for (key, spec) in deps {
            let mut package = spec.get("package").and_then(|p| p.as_str());
            if spec.get("workspace").and_then(|w| w.as_bool()) == Some(true) {
                let entry = ws_deps.and_then(|d| d.get(key));
                package = package.or(entry
                    .and_then(|e| e.get("package"))
                    .and_then(|p| p.as_str()));
            }
            out.push((package.unwrap_or(key).to_string(), table.clone()));
        }
    }
    out
}

/// Issue 15, item 1: evaluation runs on the actors, so the learner no longer links the actor
/// crate (environments, MuJoCo).
#[test]
fn learner_does_not_depend_on_dail_actor() {
    let root = root();
    let ws = manifest(&root.join("Cargo.toml"));
    let learner = manifest(&root.join("learner/Cargo.toml"));
    let deps = dependencies(&learner, &ws);
    assert!(
        deps.iter().any(|(p, _)| p == "dail-common"),
        "learner/Cargo.toml: dependencies not read (no dail-common among {deps:?})"
    );
    let actor: Vec<&String> = deps
        .iter()
        .filter(|(p, _)| p == "dail-actor")
        .map(|(_, t)| t)
        .collect();
    assert!(
        actor.is_empty(),
        "learner/Cargo.toml depends on dail-actor (in [{}])",
        actor
            .iter()
            .map(|t| t.as_str())
            .collect::<Vec<_>>()
            .join("], [")
    );
}

/// The dependency reader above sees a dependency however it is written (so the check cannot
/// pass because it missed one), and finds none where there is none.
#[test]
fn dependency_check_sees_every_form_of_a_dependency() {
    let ws: toml::Table = r#"
        [workspace.dependencies]
        dail-common = { path = "common" }
        act = { path = "actor", package = "dail-actor" }
    "#
    .parse()
    .expect("workspace");
    let forms = [
        "[dependencies]\ndail-actor = { path = \"../actor\" }",
        "[dependencies]\nenvs = { path = \"../actor\", package = \"dail-actor\" }",
        "[dependencies]\nact = { workspace = true }",
        "[dev-dependencies]\ndail-actor.workspace = true",
        "[target.'cfg(unix)'.dependencies]\ndail-actor = \"0.1\"",
    ];
    for form in forms {
        let m: toml::Table = form.parse().expect("manifest");
        let deps = dependencies(&m, &ws);
        assert!(
            deps.iter().any(|(p, _)| p == "dail-actor"),
            "missed dail-actor in {form:?}: {deps:?}"
        );
    }
    let m: toml::Table = "[dependencies]\ndail-common.workspace = true\nrayon = \"1\""
        .parse()
        .expect("manifest");
    let deps = dependencies(&m, &ws);
    assert_eq!(
        deps,
        vec![
            ("dail-common".to_string(), "dependencies".to_string()),
            ("rayon".to_string(), "dependencies".to_string())
        ]
    );
}
