//! rd: rate-distortion of lfw against the codecs people use (issue 4).
//!
//! ```text
//! cargo run --release -p lfw-tools --bin rd -- DATASET_DIR... [--quick] [--out DIR] [--force]
//!     [--reference DIR] [--no-peers] [--peers-from DIR]
//! ```
//!
//! For each dataset (a folder of `view_RR_CC.png`) it runs lfw at a sweep of
//! settings through the library API and, when installed, the peers on the
//! same views in the same run: JPEG 2000 per view (`opj_compress -r R`),
//! JPEG XL per view (`cjxl -d D -e 7`), AV1 pseudo-video (ffmpeg + libaom-av1,
//! cpu-used 6, crf 8..63, decoded by libdav1d), HEVC pseudo-video (ffmpeg + libx265,
//! 4:4:4, views in serpentine order, fixed QP) and the lossless references
//! (`zstd -19` on the raw samples, `cjxl -d 0`, `opj_compress` lossless).
//! Metrics follow /work/shared/reference/README.md (one MSE over all views,
//! BT.601 full range, PSNR-YUV = (6Y + U + V) / 8). The fixed JPEG Pleno
//! (jplm) points of `REFERENCE/peers-<dataset>.jsonl` join the plot and the
//! bpp-matched table as a reference curve; measured peer points are compared
//! with that file's points of the same setting.
//!
//! Writes into `--out` (default `docs/`, or `target/rd-quick/` with
//! `--quick`), per dataset: `rd-<dataset>.md` (machine, versions, skipped
//! peers, tables, bpp-matched comparison), `rd-<dataset>.jsonl` and
//! `rd-<dataset>.svg` (PSNR-YUV against bpp, log axis, SVG written by hand). `--quick` keeps the centre
//! 3x3 views and one setting per codec: a smoke test.

#[path = "../rd/common.rs"]
mod common;
#[path = "../rd/lfw_sweep.rs"]
mod lfw_sweep;
#[path = "../rd/peers.rs"]
mod peers;
#[path = "../rd/report.rs"]
mod report;

use common::{Point, Res, Views};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

struct Opts {
    datasets: Vec<PathBuf>,
    quick: bool,
    out: Option<PathBuf>,
    force: bool,
    reference: Option<PathBuf>,
    no_peers: bool,
    peers_from: Option<PathBuf>,
}

fn parse_args() -> Res<Opts> {
    let mut o = Opts {
        datasets: Vec::new(),
        quick: false,
        out: None,
        force: false,
        reference: None,
        no_peers: false,
        peers_from: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--quick" => o.quick = true,
            "--force" => o.force = true,
            "--no-peers" => o.no_peers = true,
            "--peers-from" => {
                o.peers_from = Some(args.next().ok_or("--peers-from needs a folder")?.into())
            }
            "--out" => o.out = Some(args.next().ok_or("--out needs a folder")?.into()),
            "--reference" => {
                o.reference = Some(args.next().ok_or("--reference needs a folder")?.into())
            }
            "-h" | "--help" => {
                println!("usage: rd DATASET_DIR... [--quick] [--out DIR] [--force] [--reference DIR] [--no-peers] [--peers-from DIR]");
                std::process::exit(0);
            }
            s if s.starts_with("--") => return Err(format!("unknown option {s}")),
            _ => o.datasets.push(a.into()),
        }
    }
    if o.datasets.is_empty() {
        return Err("usage: rd DATASET_DIR... [--quick] [--out DIR] [--force] [--reference DIR] [--no-peers] [--peers-from DIR]".into());
    }
    Ok(o)
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    format!("{cores} cores available, {cpu}")
}

fn utc_now() -> String {
    std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%d %H:%M UTC"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

fn write_new(path: &Path, text: &str, force: bool) -> Res<()> {
    if path.exists() && !force {
        return Err(format!(
            "{} exists (use --force to overwrite)",
            path.display()
        ));
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

fn main() {
    if let Err(e) = real_main() {
        eprintln!("rd: {e}");
        std::process::exit(2);
    }
}

fn real_main() -> Res<()> {
    let o = parse_args()?;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = o.out.clone().unwrap_or_else(|| {
        if o.quick {
            root.join("target/rd-quick")
        } else {
            root.join("docs")
        }
    });
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    // Refuse before spending minutes on the runs.
    let mut outputs = vec![out.join("rd-results.md")];
    for d in &o.datasets {
        let name = d
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        outputs.push(out.join(format!("rd-{name}.jsonl")));
        outputs.push(out.join(format!("rd-{name}.svg")));
    }
    if !o.force {
        if let Some(p) = outputs.iter().find(|p| p.exists()) {
            return Err(format!("{} exists (use --force to overwrite)", p.display()));
        }
    }

    let (peers, skipped) = if o.no_peers || o.peers_from.is_some() {
        (
            Vec::new(),
            peers::PeerKind::ALL
                .iter()
                .map(|&k| {
                    let why = match &o.peers_from {
                        Some(d) => format!("not re-run: points reloaded from {}", d.display()),
                        None => "--no-peers".to_string(),
                    };
                    (k, why)
                })
                .collect(),
        )
    } else {
        peers::detect()
    };
    for (k, why) in &skipped {
        eprintln!("rd: skipping {}: {why}", k.codec());
    }
    let tmp = std::env::temp_dir().join(format!("lfw-rd-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;

    for d in &o.datasets {
        let mut lfw_skip = None;
        let mut sections = String::new();
        let mut skipped = skipped.clone();
        let views = Views::load(d, o.quick.then_some(3))?;
        eprintln!(
            "rd: {}: {}x{} views of {}x{}",
            views.name, views.rows, views.cols, views.w, views.h
        );
        let mut points: Vec<Point> = Vec::new();
        match lfw_sweep::run(&views, o.quick) {
            Ok(p) => points.extend(p),
            Err(e) => {
                eprintln!("rd: lfw sweep skipped: {e}");
                lfw_skip = Some(e);
            }
        }
        if let Some(dir) = &o.peers_from {
            // Peer points an earlier run of this tool measured on this machine.
            let f = dir.join(format!("rd-{}.jsonl", views.name));
            let text = std::fs::read_to_string(&f).map_err(|e| format!("{}: {e}", f.display()))?;
            for l in text.lines().filter(|l| !l.trim().is_empty()) {
                let p = Point::from_jsonl(l)?;
                if !p.codec.starts_with("lfw") {
                    points.push(p);
                }
            }
        }
        for peer in &peers {
            match peers::run_peer(peer.kind, &views, &tmp, o.quick) {
                Ok(p) => points.extend(p),
                Err(e) => {
                    eprintln!("rd: {} failed on {}: {e}", peer.kind.codec(), views.name);
                    skipped.push((peer.kind, format!("failed on {}: {e}", views.name)));
                }
            }
        }
        let refdir = o
            .reference
            .clone()
            .unwrap_or_else(|| d.join("../../reference"));
        let reffile = refdir.join(format!("peers-{}.jsonl", views.name));
        // The reference points were measured on the full grid: compare only full runs.
        let reference: Vec<Point> = match std::fs::read_to_string(&reffile) {
            Ok(text) if !o.quick => text
                .lines()
                .filter(|l| !l.trim().is_empty())
                .map(Point::from_jsonl)
                .collect::<Res<_>>()?,
            Ok(_) => Vec::new(),
            Err(e) => {
                eprintln!("rd: no reference points ({}: {e})", reffile.display());
                Vec::new()
            }
        };
        let jplm: Vec<Point> = reference
            .iter()
            .filter(|p| p.codec.starts_with("jplm"))
            .cloned()
            .collect();

        let jsonl: String = points.iter().map(|p| p.to_jsonl() + "\n").collect();
        write_new(
            &out.join(format!("rd-{}.jsonl", views.name)),
            &jsonl,
            o.force,
        )?;
        let title = format!(
            "{}: {}x{} views of {}x{}, PSNR-YUV against bpp",
            views.name, views.rows, views.cols, views.w, views.h
        );
        write_new(
            &out.join(format!("rd-{}.svg", views.name)),
            &report::svg(&title, &points, &jplm),
            o.force,
        )?;
        let _ = writeln!(
            sections,
            "\n## {} ({}x{} views of {}x{}, {} pixels)\n\n![PSNR-YUV against bpp](rd-{}.svg)\n",
            views.name,
            views.rows,
            views.cols,
            views.w,
            views.h,
            views.pixels(),
            views.name
        );
        sections.push_str(&report::table(&points, &reference));
        if !jplm.is_empty() {
            let _ = writeln!(
                sections,
                "\nJPEG Pleno 4D-Transform (jplm), fixed points from `{}` (not re-run):\n",
                reffile.display()
            );
            sections.push_str(&report::table(&jplm, &[]));
        }
        sections.push_str("\nPSNR-YUV (dB) at matched bit rates (linear in log bpp between measured points; – where a curve does not reach that rate):\n\n");
        sections.push_str(&report::matched(&points, &jplm));
        let mut md = String::new();
        let _ = writeln!(
            md,
            "# Rate-distortion: lfw against JPEG 2000, JPEG XL, HEVC and AV1 pseudo-video and JPEG Pleno\n"
        );
        let _ = writeln!(
            md,
            "Generated by `cargo run --release -p lfw-tools --bin rd -- {}{}` on {}, {}.\n",
            o.datasets
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(" "),
            if o.quick { " --quick" } else { "" }.to_string()
                + &o.peers_from
                    .as_ref()
                    .map(|d| format!(" --peers-from {}", d.display()))
                    .unwrap_or_default(),
            utc_now(),
            machine()
        );
        md.push_str("Metrics as in `/work/shared/reference/README.md`: bpp = 8 bytes / pixels over all views; one MSE over all samples of all views, peak 255; Y, U, V by BT.601 full range; PSNR-YUV = (6 Y + U + V) / 8. Times are wall seconds on this machine, including process start-up for the per-view peers (one process per view), and are noisy (the machine is shared).\n\n");
        md.push_str("Peers run in this session:\n\n");
        for p in &peers {
            let _ = writeln!(md, "- `{}`: {}", p.kind.codec(), p.version);
        }
        if let Some(dir) = &o.peers_from {
            // The versions that earlier run recorded.
            let f = dir.join(format!("rd-{}.md", views.name));
            let old = std::fs::read_to_string(&f).unwrap_or_default();
            let _ = writeln!(
                md,
                "none; their points are those `rd` measured on this machine in an earlier run, reloaded from `{}`, with these versions:\n",
                dir.display()
            );
            for l in old
                .lines()
                .skip_while(|l| !l.starts_with("Peers run in this session"))
                .skip(1)
                .take_while(|l| !l.starts_with("Skipped"))
                .filter(|l| l.starts_with("- "))
            {
                let _ = writeln!(md, "{l}");
            }
        }
        if skipped.is_empty() && lfw_skip.is_none() {
            md.push_str("\nSkipped: none.\n");
        } else {
            md.push_str("\nSkipped:\n\n");
            for (k, why) in &skipped {
                let _ = writeln!(md, "- `{}`: {why}", k.codec());
            }
            if let Some(e) = &lfw_skip {
                let _ = writeln!(md, "- lfw: {e}");
            }
        }
        md.push_str(&sections);
        write_new(&out.join(format!("rd-{}.md", views.name)), &md, o.force)?;
        if !skipped.is_empty() {
            eprintln!(
                "rd: skipped peers: {}",
                skipped
                    .iter()
                    .map(|(k, _)| k.codec())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    eprintln!("rd: wrote {}", out.display());
    Ok(())
}
