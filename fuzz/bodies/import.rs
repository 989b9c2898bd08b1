//! `.npy` and PNG import under a small memory budget: byte 0 picks the
//! importer (even: `.npy` bytes through `field::npy::parse`; odd: the rest
//! is a PNG, written as the one view of a folder, or as both views of a
//! 1 x 2 grid when bit 1 is set, read by `field::views::read`). Declared
//! sizes beyond the budget must be an error before anything that size is
//! allocated; nothing may panic, and a field that imports holds what its
//! dims say.
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::field::{memory, npy, views};
use std::path::PathBuf;
use std::sync::OnceLock;

/// The budget of the target: 64 MiB (a claim above it is refused).
const BUDGET: u64 = 64 << 20;

/// A folder of this process for the views (removed and made again per input).
fn scratch() -> &'static PathBuf {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| std::env::temp_dir().join(format!("lfw-fuzz-import-{}", std::process::id())))
}

/// The target: any input may fail; none may panic.
pub fn run(data: &[u8]) {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    memory::set_budget(BUDGET);
    let field = if mode & 1 == 0 {
        npy::parse(rest)
    } else {
        let dir = scratch();
        let _ = std::fs::remove_dir_all(dir);
        if std::fs::create_dir_all(dir).is_err() {
            return;
        }
        let names: &[&str] = if mode & 2 == 0 {
            &["view_00_00.png"]
        } else {
            &["view_00_00.png", "view_00_01.png"]
        };
        for n in names {
            if std::fs::write(dir.join(n), rest).is_err() {
                return;
            }
        }
        views::read(dir)
    };
    if let Ok(lf) = field {
        let d = lf.dims();
        let n = d.iter().product::<usize>() * lf.channels();
        assert_eq!(lf.samples().len(), n);
        assert!((n * lf.sample_type().bytes()) as u64 <= BUDGET);
    }
}
