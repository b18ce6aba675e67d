//! What the MuJoCo environments ([`super::adroit`], [`super::dmc`]) share: MuJoCo's messages
//! routed to the `log` crate, installed once per process before the first model is compiled, and
//! each MJCF file compiled once per process (later envs get copies, `mj_copyModel`).
//!
//! Every model of this crate is compiled through [`model`], so the log hook's safety argument
//! (nothing else uses MuJoCo while it is installed) holds for all of them.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use mujoco_rs::prelude::MjModel;

use super::EnvError;

/// The model compiled from `dir/xml`, compiled on the first call for that file and copied after.
/// `assets_var` names the environment variable that overrides `dir` (for the error message).
pub(crate) fn model(
    dir: &Path,
    xml: &str,
    env: &'static str,
    assets_var: &'static str,
) -> Result<MjModel, EnvError> {
    static CACHE: OnceLock<Mutex<Vec<(PathBuf, MjModel)>>> = OnceLock::new();
    let mut cache = CACHE
        .get_or_init(|| Mutex::new(Vec::new()))
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    static LOG_HOOK: std::sync::Once = std::sync::Once::new();
    // SAFETY: every use of MuJoCo in this process goes through this function first (the envs
    // compile their models here before any other MuJoCo call), and the first call installs the
    // hook under the cache lock before any model exists: no other thread uses MuJoCo meanwhile.
    LOG_HOOK.call_once(|| unsafe { mujoco_rs::prelude::install_logging_hook() });
    let path = dir.join(xml);
    if let Some((_, m)) = cache.iter().find(|(p, _)| *p == path) {
        return Ok(m.clone());
    }
    let model = compile(&path, env, assets_var)?;
    let copy = model.clone();
    cache.push((path, model));
    Ok(copy)
}

/// Compiles the MJCF file `path`.
fn compile(path: &Path, env: &'static str, assets_var: &'static str) -> Result<MjModel, EnvError> {
    if !path.is_file() {
        return Err(EnvError::MissingAssets {
            env,
            path: path.display().to_string(),
            var: assets_var,
        });
    }
    MjModel::from_xml(path).map_err(|e| EnvError::ModelLoad {
        env,
        msg: format!("{}: {e}", path.display()).replace(['\n', '\r'], " "),
    })
}

/// A MuJoCo env family's model folder: `$var` when set, else `third_party/<sub>` of this
/// workspace (filled by `scripts/setup_mujoco.sh`).
pub(crate) fn assets_dir(var: &str, sub: &str) -> std::path::PathBuf {
    match std::env::var_os(var) {
        Some(dir) => std::path::PathBuf::from(dir),
        None => std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../third_party")
            .join(sub),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_model_files_name_the_setup_script_and_the_variable() {
        let err = model(
            Path::new("/nonexistent/adroit_hand"),
            "adroit_door.xml",
            "AdroitHandDoor-v1",
            "DAIL_ADROIT_ASSETS",
        )
        .unwrap_err();
        assert!(matches!(err, EnvError::MissingAssets { .. }));
        let msg = err.to_string();
        assert!(msg.contains("run scripts/setup_mujoco.sh"), "{msg}");
        assert!(msg.contains("DAIL_ADROIT_ASSETS"), "{msg}");
        assert!(!msg.contains('\n'));
    }

    #[test]
    fn a_broken_model_file_is_a_load_error() {
        let dir = std::env::temp_dir().join(format!("dail-mujoco-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("bad.xml"), "<mujoco><worldbody><geom/></mujoco>").unwrap();
        let err = model(&dir, "bad.xml", "X", "X_ASSETS").unwrap_err();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(matches!(err, EnvError::ModelLoad { .. }), "{err}");
        assert!(!err.to_string().contains('\n'), "{err}");
    }
}
