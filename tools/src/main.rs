//! lfw-bench: the speed-against-error benchmark (issue 7). Filled in by the benchmark work.
fn main() {
    eprintln!("lfw-bench: not built yet");
    std::process::exit(2);
}
