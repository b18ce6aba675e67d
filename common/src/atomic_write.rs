//! Atomic file writes, the one way every file of a run (checkpoints, metrics, summaries,
//! demonstrations, plots, actor snapshots, scale requests) reaches its final name.
//!
//! The bytes go to a fresh temporary file beside the target (`<name>.<random>.tmp`, made by
//! `tempfile`), which is fsynced and renamed over the target; then the directory is fsynced, so
//! the rename itself survives a crash. A reader therefore sees the old file or the new one,
//! never a part; a failed write removes its temporary file and leaves the target untouched. A
//! crash can leave a temporary file behind, which no reader takes for the target (checkpoints
//! delete stale ones on their next write).

use std::io::{self, Write};
use std::path::Path;

/// Writes `bytes` to `path` atomically (see the module docs). The parent directory must
/// exist. The new file gets the permissions a plain `File::create` gives (`0o666` less the
/// umask), not `tempfile`'s owner-only default.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"))?;
    let mut prefix = name.to_owned();
    prefix.push(".");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    sync_dir(dir)
}

/// Makes a rename or deletion in `dir` durable.
pub fn sync_dir(dir: &Path) -> io::Result<()> {
    #[cfg(unix)]
    std::fs::File::open(dir)?.sync_all()?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect()
    }

    #[test]
    fn replaces_the_file_whole_and_leaves_no_temporary_file() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let path = dir.join("metrics.csv");
        write_atomic(&path, b"old\n").unwrap();
        write_atomic(&path, b"new contents\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new contents\n");
        assert_eq!(names(dir), ["metrics.csv"]);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode();
            let plain = dir.join("plain");
            std::fs::File::create(&plain).unwrap();
            let want = std::fs::metadata(&plain).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, want & 0o777);
        }
    }

    #[test]
    fn a_failed_rename_keeps_the_target_and_removes_the_temporary_file() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        // A directory cannot be replaced by a file: the rename fails.
        let target = dir.join("taken");
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("inside"), b"kept").unwrap();
        assert!(write_atomic(&target, b"x").is_err());
        assert_eq!(std::fs::read(target.join("inside")).unwrap(), b"kept");
        assert_eq!(names(dir), ["taken"]);
        assert!(write_atomic(&dir.join("missing").join("f"), b"x").is_err());
    }
}
