//! Build script shared by the crates whose binaries or test binaries link MuJoCo (through
//! `dail-actor`'s `mujoco-rs`): checks that the library that `scripts/setup_mujoco.sh` unpacks
//! is there, and gives every binary, test, example and benchmark of the crate an rpath to its
//! folder, so they run without `LD_LIBRARY_PATH`.
//!
//! The folder is `MUJOCO_DYNAMIC_LINK_DIR` (which `.cargo/config.toml` sets to
//! `third_party/mujoco/lib`, made absolute by Cargo), or that same default when it is unset.

use std::env;
use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let dir = env::var_os("MUJOCO_DYNAMIC_LINK_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.join("../third_party/mujoco/lib"));
    let lib = dir.join("libmujoco.so");
    println!("cargo::rerun-if-changed={}", lib.display());
    let dir = match lib.canonicalize() {
        Ok(real) if real.is_file() => dir.canonicalize().unwrap_or(dir),
        _ => {
            println!(
                "cargo::error=the MuJoCo library {} is missing: run scripts/setup_mujoco.sh",
                lib.display()
            );
            return;
        }
    };
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
