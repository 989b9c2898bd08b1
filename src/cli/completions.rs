//! `lfw completions SHELL`: a completion script, generated from the same
//! clap definitions as the commands, so it cannot drift from them.
use super::util;
use lfw::Result;

/// Print a shell completion script.
#[derive(clap::Args)]
#[command(after_help = "\
Install it where the shell looks, e.g.
  lfw completions bash > ~/.local/share/bash-completion/completions/lfw
  lfw completions zsh > ~/.zfunc/_lfw        # with fpath+=(~/.zfunc) in .zshrc
  lfw completions fish > ~/.config/fish/completions/lfw.fish")]
pub struct Args {
    /// The shell.
    #[arg(value_enum)]
    shell: clap_complete::Shell,
}

/// Runs `lfw completions`.
pub fn run(a: Args) -> Result<()> {
    let mut script = Vec::new();
    clap_complete::generate(a.shell, &mut super::command(), "lfw", &mut script);
    util::write_stdout(&script)
}
