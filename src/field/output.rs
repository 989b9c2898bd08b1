//! Writing outputs safely: what `--force` may replace ([`check_output`]),
//! and the temporary sibling a file is written through before its rename
//! ([`temp_sibling`]), with the removal of those a killed run left behind
//! ([`remove_stale_temps`]).

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Checks that `path` may be written: [`Error::Exists`] when something is
/// there and `force` is false; with `force`, only a regular file is ever
/// replaced: a symbolic link (even to a regular file: it would be replaced
/// by a file), a folder, a device or a pipe is an error.
pub fn check_output(path: &Path, force: bool) -> Result<()> {
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(Error::io(path, e)),
    };
    if !force {
        return Err(Error::Exists(path.to_path_buf()));
    }
    let t = meta.file_type();
    if t.is_file() {
        return Ok(());
    }
    let kind = if t.is_symlink() {
        "a symbolic link"
    } else if t.is_dir() {
        "a folder"
    } else {
        "a device, pipe or socket"
    };
    Err(Error::io(
        path,
        std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            format!("is {kind}, not a regular file: --force replaces regular files only"),
        ),
    ))
}

/// `dir/.NAME.PID.tmp` beside `path` (`NAME` its file name).
pub fn temp_sibling(path: &Path) -> PathBuf {
    path.with_file_name(format!(".{}.{}.tmp", file_name(path), std::process::id()))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into())
}

/// Removes the temporaries `.NAME.PID.tmp` of `path` that an interrupted
/// run left behind: regular files only, and only where process `PID` no
/// longer exists (`/proc/PID`; nothing is removed where `/proc` is not
/// there to tell, nor for a PID that is alive, be it another writer of the
/// same output or an unrelated process that reuses the number).
pub fn remove_stale_temps(path: &Path) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let prefix = format!(".{}.", file_name(path));
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(&prefix))
            .and_then(|r| r.strip_suffix(".tmp"))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let regular = e.file_type().is_ok_and(|t| t.is_file());
        if regular && pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}
