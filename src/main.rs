//! The `lfw` command line tool. Each command lives in its own file under `src/cli/`.
mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
