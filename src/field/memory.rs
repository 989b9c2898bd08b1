//! The memory budget: every allocation whose size comes from input (a
//! stream header, a `.npy` or PNG header, synthetic dims) goes through
//! [`check`] or [`try_vec`], so that a claim the machine cannot hold is an
//! [`Error::Limit`] naming the budget and the request, never an abort.
//!
//! The budget is process-wide. Until [`set_budget`] is called it is
//! [`machine_default`]: half of the machine's memory (`MemTotal` in
//! `/proc/meminfo`), or [`FALLBACK_BUDGET`] where that cannot be read. It
//! bounds each large allocation on its own (and the planned total of one
//! operation, where the operation knows it), not the sum over the process.

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicU64, Ordering};

/// The budget when the machine's memory is unknown: 8 GiB.
pub const FALLBACK_BUDGET: u64 = 8 << 30;

/// 0: not set yet (use [`machine_default`]).
static BUDGET: AtomicU64 = AtomicU64::new(0);

/// What [`Error::Limit`] names for the budget.
pub const WHAT: &str = "memory budget";

/// Half of the machine's memory, from `/proc/meminfo` (`MemTotal`), or
/// [`FALLBACK_BUDGET`] where it cannot be read; at most half of the
/// process's address-space limit (`ulimit -v`, from `/proc/self/limits`).
pub fn machine_default() -> u64 {
    let total = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("MemTotal:"))?;
            let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kib.saturating_mul(1024) / 2)
        })
        .filter(|&b| b > 0)
        .unwrap_or(FALLBACK_BUDGET);
    // "Max address space   <soft>   <hard>   bytes" ("unlimited" parses as none).
    let rlimit = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("Max address space"))?;
            line["Max address space".len()..]
                .split_whitespace()
                .next()?
                .parse::<u64>()
                .ok()
        })
        .map_or(u64::MAX, |b| b / 2);
    total.min(rlimit).max(1 << 20)
}

/// The budget in force, in bytes.
pub fn budget() -> u64 {
    match BUDGET.load(Ordering::Relaxed) {
        0 => {
            let b = machine_default();
            BUDGET.store(b, Ordering::Relaxed);
            b
        }
        b => b,
    }
}

/// Sets the budget (bytes, at least 1 MiB) for the rest of the process.
pub fn set_budget(bytes: u64) {
    BUDGET.store(bytes.max(1 << 20), Ordering::Relaxed);
}

/// Parses a size: a number of bytes with an optional suffix `K`, `M`, `G`
/// or `T` (powers of 1024, an optional `i`/`iB`/`B` after it), e.g. `512M`,
/// `4GiB`, `1073741824`.
pub fn parse_size(s: &str) -> Result<u64> {
    let bad = || Error::param(format!("bad memory size '{s}' (e.g. 512M, 4G, 1073741824)"));
    let t = s.trim();
    let t = t.strip_suffix('B').unwrap_or(t);
    let t = t.strip_suffix('i').unwrap_or(t);
    let (num, shift) = match t.chars().last() {
        Some('K' | 'k') => (&t[..t.len() - 1], 10),
        Some('M' | 'm') => (&t[..t.len() - 1], 20),
        Some('G' | 'g') => (&t[..t.len() - 1], 30),
        Some('T' | 't') => (&t[..t.len() - 1], 40),
        _ => (t, 0),
    };
    let v: f64 = num.trim().parse().map_err(|_| bad())?;
    let bytes = v * (1u64 << shift) as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(bad());
    }
    Ok(bytes as u64)
}

/// Checks that `bytes` (`None`: the count overflowed) fit the budget:
/// [`Error::Limit`] naming `what` (what the memory is for) otherwise.
pub fn check(what: &'static str, bytes: Option<u64>) -> Result<u64> {
    let limit = budget();
    match bytes {
        Some(b) if b <= limit => Ok(b),
        b => Err(Error::Limit {
            what,
            value: b.unwrap_or(u64::MAX),
            limit,
        }),
    }
}

/// Bytes of `n` values of `T`, `None` on overflow.
pub fn bytes_of<T>(n: u64) -> Option<u64> {
    n.checked_mul(std::mem::size_of::<T>() as u64)
}

/// `vec![value; n]`, checked against the budget and allocated with
/// `try_reserve_exact`, so that a refused allocation is an error.
pub fn try_vec<T: Clone>(what: &'static str, n: usize, value: T) -> Result<Vec<T>> {
    let mut v = try_with_capacity(what, n)?;
    v.resize(n, value);
    Ok(v)
}

/// An empty vector with room for `n` values, checked as [`try_vec`].
pub fn try_with_capacity<T>(what: &'static str, n: usize) -> Result<Vec<T>> {
    let bytes = check(what, bytes_of::<T>(n as u64))?;
    let mut v = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| Error::param(format!("{what}: the system refused {bytes} bytes")))?;
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("512M").unwrap(), 512 << 20);
        assert_eq!(parse_size("4GiB").unwrap(), 4 << 30);
        assert_eq!(parse_size("1.5K").unwrap(), 1536);
        assert_eq!(parse_size("1000").unwrap(), 1000);
        for bad in ["", "x", "-1G", "0", "1Q", "nanG"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn over_budget_is_an_error() {
        let e = try_vec::<u64>("test", usize::MAX / 2, 0).unwrap_err();
        assert!(matches!(e, Error::Limit { what: "test", .. }), "{e}");
        assert_eq!(try_vec::<u8>("test", 10, 7).unwrap(), vec![7; 10]);
    }
}
