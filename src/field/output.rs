//! Writing outputs safely: what `--force` may replace ([`check_output`]),
//! and the temporary sibling a file is written through before its rename
//! ([`temp_sibling`], [`Temp`]), with the removal of those a killed run left
//! behind ([`remove_stale_temps`], [`remove_stale_temp_folders`]) and of
//! those of this process when it is interrupted ([`remove_live_temps`],
//! which the CLI calls on SIGINT, SIGTERM and SIGHUP).

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// The temporaries of this process that exist now ([`Temp`]).
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live() -> MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// A temporary file or folder beside an output (its [`temp_sibling`]),
/// registered while it exists: dropped without [`Temp::commit`] it is
/// removed, and [`remove_live_temps`] removes it when the process is
/// interrupted. Creation, commit and removal hold one lock, so an
/// interrupt never leaves a temporary behind that it did not see.
#[derive(Debug)]
pub struct Temp {
    path: PathBuf,
    folder: bool,
    committed: bool,
}

impl Temp {
    /// Creates the temporary file for `output`, and opens it for writing.
    pub fn file(output: &Path) -> Result<(Temp, std::fs::File)> {
        let path = temp_sibling(output);
        let mut live = live();
        let f = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
        live.push(path.clone());
        Ok((
            Temp {
                path,
                folder: false,
                committed: false,
            },
            f,
        ))
    }

    /// Creates the temporary folder for `output` (a fresh, empty one).
    pub fn folder(output: &Path) -> Result<Temp> {
        let path = temp_sibling(output);
        let mut live = live();
        std::fs::create_dir(&path).map_err(|e| Error::io(&path, e))?;
        live.push(path.clone());
        Ok(Temp {
            path,
            folder: true,
            committed: false,
        })
    }

    /// Creates the file `name` in a temporary folder, under the lock that
    /// [`remove_live_temps`] takes: once an interrupt has removed the
    /// folder, no file is made in it again.
    pub fn create_in(&self, name: &str) -> Result<(PathBuf, std::fs::File)> {
        let path = self.path.join(name);
        let _live = live();
        let f = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
        Ok((path, f))
    }

    /// Where the temporary is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the temporary to `output` (for a folder, `output` must be
    /// missing or an empty folder). On error the temporary is removed.
    pub fn commit(mut self, output: &Path) -> Result<()> {
        let mut live = live();
        let res = std::fs::rename(&self.path, output);
        if res.is_ok() {
            self.committed = true;
            live.retain(|p| p != &self.path);
        }
        drop(live);
        res.map_err(|e| Error::io(output, e))
    }
}

impl Drop for Temp {
    fn drop(&mut self) {
        if self.committed {
            return;
        }
        let mut live = live();
        let _ = if self.folder {
            std::fs::remove_dir_all(&self.path)
        } else {
            std::fs::remove_file(&self.path)
        };
        live.retain(|p| p != &self.path);
    }
}

/// Removes every temporary of this process that exists now ([`Temp`]), for
/// a process that is about to end on a signal: the lock stays held, so no
/// temporary is created or renamed after this call (the threads that try
/// wait until the process exits).
pub fn remove_live_temps() {
    let mut live = live();
    for p in live.drain(..) {
        let folder = std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_dir());
        let _ = if folder {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
    }
    std::mem::forget(live);
}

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

/// `dir/.NAME.PID.tmp` beside `path` (`NAME` its file name; `out` for a
/// path without one).
pub fn temp_sibling(path: &Path) -> PathBuf {
    path.with_file_name(format!(".{}.{}.tmp", file_name(path), std::process::id()))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into())
}

/// The entries `.NAME.PID.tmp` beside `path` whose process `PID` is not
/// this one and no longer exists (`/proc/PID`); none where `/proc` is not
/// there to tell.
fn dead_temps(path: &Path) -> Vec<std::fs::DirEntry> {
    if !Path::new("/proc/self").exists() {
        return Vec::new();
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let prefix = format!(".{}.", file_name(path));
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter(|e| {
            let name = e.file_name();
            name.to_str()
                .and_then(|n| n.strip_prefix(&prefix))
                .and_then(|r| r.strip_suffix(".tmp"))
                .and_then(|p| p.parse::<u32>().ok())
                .is_some_and(|pid| {
                    pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists()
                })
        })
        .collect()
}

/// Removes the temporaries `.NAME.PID.tmp` of `path` that an interrupted
/// run left behind: regular files only, and only where process `PID` no
/// longer exists (`/proc/PID`; nothing is removed where `/proc` is not
/// there to tell, nor for a PID that is alive, be it another writer of the
/// same output or an unrelated process that reuses the number).
pub fn remove_stale_temps(path: &Path) {
    for e in dead_temps(path) {
        if e.file_type().is_ok_and(|t| t.is_file()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Removes the temporary folders `.NAME.PID.tmp` of the view folder `path`
/// that an interrupted run left behind: only a folder (not a link) of a
/// process that no longer exists, as [`remove_stale_temps`], and only when
/// it holds nothing but what a view export writes (`view_*.png` and their
/// `.view_*.tmp` temporaries).
pub fn remove_stale_temp_folders(path: &Path) {
    for e in dead_temps(path) {
        if !e.file_type().is_ok_and(|t| t.is_dir()) {
            continue;
        }
        let Ok(inside) = std::fs::read_dir(e.path()) else {
            continue;
        };
        let ours = inside.flatten().all(|f| {
            let n = f.file_name();
            let n = n.to_string_lossy();
            f.file_type().is_ok_and(|t| t.is_file())
                && ((n.starts_with("view_") && n.ends_with(".png"))
                    || (n.starts_with(".view_") && n.ends_with(".tmp")))
        });
        if ours {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}
