//! Helpers shared by the commands: safe output files, JSON, progress bars.
use lfw::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Fails with [`Error::Exists`] when `path` exists and `force` is false,
/// and, even with `force`, when it is not a regular file
/// ([`lfw::field::check_output`]).
pub fn check_output(path: &Path, force: bool) -> Result<()> {
    lfw::field::check_output(path, force)
}

/// [`check_output`], and an error when `path` is one of `inputs` (the same
/// file by device and inode, whatever the names): `--force` must not
/// destroy what the command reads.
pub fn check_output_of(path: &Path, force: bool, inputs: &[&Path]) -> Result<()> {
    check_output(path, force)?;
    let Ok(out) = std::fs::metadata(path) else {
        return Ok(());
    };
    for input in inputs {
        if std::fs::metadata(input).is_ok_and(|m| same_file(&out, &m)) {
            return Err(Error::io(
                path,
                std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!(
                        "is the input {}: write the output under another name",
                        input.display()
                    ),
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(unix)]
fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
fn same_file(_: &std::fs::Metadata, _: &std::fs::Metadata) -> bool {
    false
}

/// Writes a file through a temporary sibling and a rename, so an interrupted
/// run never leaves a half-written file under the output name.
pub fn write_atomic(
    path: &Path,
    force: bool,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<()>,
) -> Result<()> {
    check_output(path, force)?;
    lfw::field::output::remove_stale_temps(path);
    let (tmp, file) = lfw::field::output::Temp::file(path)?;
    let mut w = std::io::BufWriter::new(file);
    write(&mut w)?;
    w.flush().map_err(|e| Error::io(tmp.path(), e))?;
    w.get_ref()
        .sync_all()
        .map_err(|e| Error::io(tmp.path(), e))?;
    drop(w);
    tmp.commit(path)
}

/// Prints a serde value as one line of JSON on stdout.
pub fn print_json(value: &impl serde::Serialize) -> Result<()> {
    let s = serde_json::to_string(value).map_err(|e| Error::param(e.to_string()))?;
    outln!("{s}")
}

/// `println!` that returns the write error instead of panicking, so a
/// closed pipe (`lfw info x.lfw | head -1`) ends the command through
/// [`is_broken_pipe`] rather than a panic.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::util::write_line(format_args!($($arg)*))
    };
}
pub(crate) use outln;

/// What [`outln!`] names as the path of its I/O errors.
const STDOUT: &str = "<standard output>";

/// Writes one line to stdout; the body of [`outln!`].
pub fn write_line(args: std::fmt::Arguments) -> Result<()> {
    writeln!(std::io::stdout().lock(), "{args}").map_err(|e| Error::io(STDOUT, e))
}

/// Writes `bytes` to stdout, with [`outln!`]'s error handling.
pub fn write_stdout(bytes: &[u8]) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(bytes)
        .and_then(|()| out.flush())
        .map_err(|e| Error::io(STDOUT, e))
}

/// True for the error of a write to stdout after its reader went away
/// (EPIPE): the reader has all it wanted, so the command ends quietly.
pub fn is_broken_pipe(e: &Error) -> bool {
    matches!(e, Error::Io { path: Some(p), source }
        if p.as_os_str() == STDOUT && source.kind() == std::io::ErrorKind::BrokenPipe)
}

/// A spinner on stderr for work that may take seconds: hidden when stderr
/// is not a terminal (indicatif draws only to one) and when the command
/// prints JSON.
pub fn spinner(msg: String, json: bool) -> indicatif::ProgressBar {
    if json {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message(msg);
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    pb
}

/// A progress bar on stderr that hides itself when stderr is not a terminal.
pub fn progress(len: u64, msg: &'static str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb.set_message(msg);
    pb
}

/// `9x9x512x512`: dims as the CLI prints and parses them (`--dims`).
pub fn dims(d: [usize; 4]) -> String {
    format!("{}x{}x{}x{}", d[0], d[1], d[2], d[3])
}

/// `a, b, c`: a list without Rust's brackets.
pub fn list<T: std::fmt::Display>(v: &[T]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The name a value has in JSON and on the command line (`cdf53`, `u8`,
/// `range`, `ycbcr601`): its serde name, never a Rust Debug name.
pub fn name(v: &impl serde::Serialize) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => "?".into(),
    }
}

/// `8-bit`, `16-bit`, `32-bit float`.
pub fn sample_type(t: lfw::SampleType) -> &'static str {
    match t {
        lfw::SampleType::U8 => "8-bit",
        lfw::SampleType::U16 => "16-bit",
        lfw::SampleType::F32 => "32-bit float",
    }
}

/// `cdf53 on the camera axes (x1, x2), cdf97 on the pixels (d1, d2)`, or
/// `haar on all four axes`.
pub fn wavelets(w: [lfw::transform::Wavelet; 2]) -> String {
    if w[0] == w[1] {
        format!("{} on all four axes", name(&w[0]))
    } else {
        format!(
            "{} on the camera axes (x1, x2), {} on the pixels (d1, d2)",
            name(&w[0]),
            name(&w[1])
        )
    }
}

/// `lo..hi` of a non-empty list of values.
pub fn span(v: &[f32]) -> String {
    let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if lo == hi {
        format!("{lo}")
    } else {
        format!("{lo}..{hi}")
    }
}
