//! `lfw man`: the man page (roff), generated from the same clap definitions
//! as the commands, so it cannot drift from them.
use super::util;
use lfw::{Error, Result};

/// Print the man page.
#[derive(clap::Args)]
#[command(after_help = "\
Install it where man looks, e.g.
  lfw man > ~/.local/share/man/man1/lfw.1
  man lfw")]
pub struct Args {}

/// Runs `lfw man`.
pub fn run(_: Args) -> Result<()> {
    let mut page = Vec::new();
    clap_mangen::Man::new(super::command())
        .render(&mut page)
        .map_err(|e| Error::param(format!("man page: {e}")))?;
    util::write_stdout(&page)
}
