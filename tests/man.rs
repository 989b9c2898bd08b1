//! `lfw man`: a roff man page that names every command and the main flags.
use std::process::Command;

#[test]
fn man_page_names_every_command() {
    let o = Command::new(env!("CARGO_BIN_EXE_lfw"))
        .arg("man")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8(o.stdout).unwrap();
    assert!(s.contains(".TH lfw 1"), "no title line");
    for cmd in [
        "render",
        "sequence",
        "demo",
        "synth",
        "compare",
        "encode",
        "decode",
        "info",
        "view",
        "progressive",
        "completions",
        "man",
    ] {
        // clap_mangen lists each subcommand as `lfw-CMD(1)` under SUBCOMMANDS.
        assert!(
            s.contains(&format!("lfw\\-{cmd}(1)")),
            "man page lacks {cmd}"
        );
    }
    assert!(
        s.contains("\\-\\-memory"),
        "man page lacks the global --memory flag"
    );
}
