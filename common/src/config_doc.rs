//! The documented TOML of a configuration: every key with its default and, above it, the doc
//! comment of its field.
//!
//! The documentation is not written twice: the sources of the config structs are compiled into
//! the binary ([`SOURCES`]) and their `///` field comments are read from there, so a new key, a
//! changed doc comment or a changed default shows in `dail config` (and in `configs/`, which
//! `scripts/gen_configs.sh` regenerates from it) without a second place to edit. Enum-valued keys
//! list their values with the variants' doc comments.
//!
//! A config struct defined in another file needs that file in [`SOURCES`]; the unit test
//! `every_key_is_documented` names any key whose doc comment cannot be found.

use std::collections::HashMap;
use std::fmt::Write as _;

use crate::config::Config;
use crate::error::CommonError;

/// The source files whose structs and enums make up [`Config`].
pub const SOURCES: [&str; 6] = [
    include_str!("config.rs"),
    include_str!("dail_gan_config.rs"),
    include_str!("dail_gan_tp_config.rs"),
    include_str!("gwil_config.rs"),
    include_str!("gama_pa_config.rs"),
    include_str!("nn.rs"),
];

/// Width the comments are wrapped to.
const WIDTH: usize = 96;

/// One field of a struct: name, type (as written) and doc comment.
#[derive(Debug, Clone)]
struct Field {
    name: String,
    ty: String,
    doc: String,
}

/// One variant of an enum: its name as serde writes it, and its doc comment.
#[derive(Debug, Clone)]
struct Variant {
    name: String,
    doc: String,
}

/// The structs and enums of [`SOURCES`], by type name.
#[derive(Debug, Default)]
struct Docs {
    structs: HashMap<String, Vec<Field>>,
    enums: HashMap<String, Vec<Variant>>,
}

/// `CamelCase` → `camel_case` (serde's `snake_case`).
fn snake(s: &str) -> String {
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if c.is_uppercase() {
            if i > 0 {
                out.push('_');
            }
            out.extend(c.to_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// Rustdoc markup that reads badly in a TOML comment: `[`x`]` links become `` `x` ``.
fn plain(doc: &str) -> String {
    doc.replace("[`", "`").replace("`]", "`")
}

impl Docs {
    fn parse(sources: &[&str]) -> Self {
        enum Mode {
            Outside,
            Struct(String, Vec<Field>),
            Enum(String, Option<String>, Vec<Variant>),
        }
        let mut docs = Docs::default();
        for src in sources {
            let mut mode = Mode::Outside;
            let mut doc: Vec<String> = vec![];
            let mut rename: Option<String> = None;
            for raw in src.lines() {
                let line = raw.trim();
                if let Some(d) = line.strip_prefix("///") {
                    doc.push(d.strip_prefix(' ').unwrap_or(d).to_string());
                    continue;
                }
                if line.starts_with("#[") {
                    if let Some(r) = line
                        .split("rename_all = \"")
                        .nth(1)
                        .and_then(|r| r.split('"').next())
                    {
                        rename = Some(r.to_string());
                    }
                    continue;
                }
                let text = plain(&doc.join(" "));
                doc.clear();
                match &mut mode {
                    Mode::Outside => {
                        if let Some(rest) = line.strip_prefix("pub struct ") {
                            if let Some(name) = rest.strip_suffix(" {") {
                                mode = Mode::Struct(name.trim().to_string(), vec![]);
                            }
                        } else if let Some(rest) = line.strip_prefix("pub enum ") {
                            if let Some(name) = rest.strip_suffix(" {") {
                                mode = Mode::Enum(name.trim().to_string(), rename.take(), vec![]);
                            }
                        }
                        if !line.is_empty() {
                            rename = None;
                        }
                    }
                    Mode::Struct(name, fields) => {
                        if line == "}" {
                            let (n, f) = (std::mem::take(name), std::mem::take(fields));
                            docs.structs.entry(n).or_insert(f);
                            mode = Mode::Outside;
                        } else if let Some(rest) = line.strip_prefix("pub ") {
                            if let Some((field, ty)) = rest.split_once(':') {
                                fields.push(Field {
                                    name: field.trim().to_string(),
                                    ty: ty.trim().trim_end_matches(',').trim().to_string(),
                                    doc: text,
                                });
                            }
                        }
                    }
                    Mode::Enum(name, rule, variants) => {
                        if line == "}" {
                            let (n, v) = (std::mem::take(name), std::mem::take(variants));
                            docs.enums.entry(n).or_insert(v);
                            mode = Mode::Outside;
                        } else if line.starts_with(|c: char| c.is_ascii_uppercase()) {
                            let ident: String = line
                                .chars()
                                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                                .collect();
                            let name = match rule.as_deref() {
                                Some("snake_case") => snake(&ident),
                                Some("lowercase") => ident.to_lowercase(),
                                _ => ident,
                            };
                            variants.push(Variant { name, doc: text });
                        }
                    }
                }
            }
        }
        docs
    }

    /// The struct named by a field type such as `RunConfig` or `crate::nn::Activation`.
    fn type_name(ty: &str) -> &str {
        let inner = ty
            .strip_prefix("Option<")
            .and_then(|t| t.strip_suffix('>'))
            .unwrap_or(ty);
        inner.rsplit("::").next().unwrap_or(inner)
    }
}

/// Wraps `text` into `# ` comment lines of at most [`WIDTH`] characters.
fn comment(out: &mut String, text: &str, indent: &str) {
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && indent.len() + 2 + line.len() + 1 + word.len() > WIDTH {
            let _ = writeln!(out, "#{indent} {line}");
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        let _ = writeln!(out, "#{indent} {line}");
    }
}

/// A TOML value on one line; `f32` fields print their shortest `f32` form (`0.0003`, not the
/// `f64` widening `0.0003000000142492354`).
fn value(v: &toml::Value, ty: &str) -> String {
    match v {
        toml::Value::Float(f) => {
            let s = if Docs::type_name(ty) == "f32" || ty.contains("<f32>") {
                format!("{}", *f as f32)
            } else {
                format!("{f}")
            };
            if s.contains(['.', 'e', 'i', 'n']) {
                s
            } else {
                format!("{s}.0")
            }
        }
        toml::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(|x| value(x, ty)).collect();
            format!("[{}]", items.join(", "))
        }
        other => other.to_string(),
    }
}

/// Writes the keys of one table: plain keys first, then sub-tables under `[prefix.key]`.
fn table(
    docs: &Docs,
    out: &mut String,
    fields: &[Field],
    t: &toml::Table,
    prefix: &str,
) -> Result<(), CommonError> {
    for f in fields {
        if docs.structs.contains_key(Docs::type_name(&f.ty)) {
            continue;
        }
        if f.doc.is_empty() {
            return Err(doc_err(format!("`{prefix}{}` has no doc comment", f.name)));
        }
        comment(out, &f.doc, "");
        if let Some(vs) = docs.enums.get(Docs::type_name(&f.ty)) {
            let _ = writeln!(out, "# One of:");
            for v in vs {
                comment(out, &format!("\"{}\": {}", v.name, v.doc), "  ");
            }
        }
        match t.get(&f.name) {
            Some(v) => {
                let _ = writeln!(out, "{} = {}", f.name, value(v, &f.ty));
            }
            None => {
                let _ = writeln!(out, "# {} = (not set)", f.name);
            }
        }
    }
    for f in fields {
        let Some(sub) = docs.structs.get(Docs::type_name(&f.ty)) else {
            continue;
        };
        let name = format!("{prefix}{}", f.name);
        let st = t
            .get(&f.name)
            .and_then(toml::Value::as_table)
            .ok_or_else(|| doc_err(format!("`{name}` is not a table")))?;
        if f.doc.is_empty() {
            return Err(doc_err(format!("`{name}` has no doc comment")));
        }
        let _ = writeln!(out);
        comment(out, &f.doc, "");
        let _ = writeln!(out, "[{name}]");
        table(docs, out, sub, st, &format!("{name}."))?;
    }
    // Keys the structs do not know (a field whose struct is in a file missing from SOURCES).
    for k in t.keys() {
        if !fields.iter().any(|f| &f.name == k) {
            return Err(doc_err(format!(
                "`{prefix}{k}` has no doc comment (is its struct's file in config_doc::SOURCES?)"
            )));
        }
    }
    Ok(())
}

/// `cfg` as TOML with every key documented, under a `header` of comment lines. Loading the text
/// gives `cfg` back. Fails, naming the key, when a key has no doc comment.
pub fn documented_toml(cfg: &Config, header: &str) -> Result<String, CommonError> {
    let docs = Docs::parse(&SOURCES);
    let fields = docs
        .structs
        .get("Config")
        .ok_or_else(|| doc_err("struct Config not found in config_doc::SOURCES".into()))?;
    let v = toml::Value::try_from(cfg).map_err(|source| CommonError::TomlWrite {
        what: format!("the config of task {}", cfg.task),
        source,
    })?;
    let t = v
        .as_table()
        .ok_or_else(|| doc_err("the config is not a table".into()))?;
    let mut out = String::new();
    for l in header.lines() {
        comment(&mut out, l, "");
    }
    if !header.is_empty() {
        let _ = writeln!(out);
    }
    table(&docs, &mut out, fields, t, "")?;
    Ok(out)
}

/// A key the docs cannot be written for.
fn doc_err(msg: String) -> CommonError {
    CommonError::Config {
        origin: "config docs".into(),
        msg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ALGOS, TASKS};

    #[test]
    fn every_key_is_documented_and_round_trips() {
        for t in TASKS {
            for a in ALGOS {
                let cfg = Config::for_task_algo(t.name, a).unwrap();
                let text = documented_toml(&cfg, "header").unwrap_or_else(|e| panic!("{e}"));
                let back = Config::from_toml_str(&text, "doc", "cartpole").unwrap();
                assert_eq!(back, cfg, "{} {a}:\n{text}", t.name);
            }
        }
    }

    #[test]
    fn docs_and_enum_values_are_shown() {
        let text = documented_toml(&Config::for_task("cartpole").unwrap(), "").unwrap();
        assert!(
            text.contains("# Discount factor γ.\ngamma = 0.99\n"),
            "{text}"
        );
        assert!(text.contains("\n[dail_gan]\n"), "{text}");
        assert!(text.contains("\"neg_log_d\": The paper's"), "{text}");
        assert!(text.contains("\"straight_through\""), "{text}");
        assert!(text.contains("lr = 0.0003\n"), "{text}");
        assert!(text.contains("hidden = [64, 64]\n"), "{text}");
        for line in text.lines() {
            assert!(line.chars().count() <= WIDTH, "too long: {line}");
        }
        // An optional key that is unset is still documented.
        let dg = Config::for_task_algo("pendulum-cartpole", "dail-gan").unwrap();
        let text = documented_toml(&dg, "").unwrap();
        assert!(
            text.contains("# benchmark_target_return = (not set)\n"),
            "{text}"
        );
    }

    #[test]
    fn snake_case_matches_serde() {
        assert_eq!(snake("StraightThrough"), "straight_through");
        assert_eq!(snake("NegLogD"), "neg_log_d");
    }
}
