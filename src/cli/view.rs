//! `lfw view`: export views of a light field as PNG.
use super::util;
use super::util::outln;
use lfw::{field, Error, LightField, Result};
use std::path::PathBuf;

/// Export views as PNG.
#[derive(clap::Args)]
#[command(after_help = "\
Without --at or --centre, OUTPUT is a folder that receives every view as
view_RR_CC.png (RR = camera row x1, CC = camera column x2), which `lfw` reads
back as the same light field. With --at R,C or --centre, OUTPUT is one PNG.
u8 fields give 8-bit PNGs, u16 fields 16-bit PNGs; f32 fields (peak 1.0)
are written as 16-bit PNGs of round(clamp(v, 0, 1) * 65535).

Examples:
  lfw view planes.npy --centre -o centre.png
  lfw view planes.npy --at 0,8 -o top-right.png
  lfw view synth:paper -o paper-views/")]
pub struct Args {
    /// Light field: .npy file, folder of views, synth:SCENE[@N1,N2,N3,N4],
    /// or a .lfw stream (one view of it is decoded alone).
    input: String,
    /// Output folder (whole grid) or PNG file (one view).
    #[arg(short, long)]
    output: PathBuf,
    /// One view: camera row R (x1) and column C (x2).
    #[arg(long, value_name = "R,C", value_parser = parse_at, conflicts_with = "centre")]
    at: Option<[usize; 2]>,
    /// One view: the centre of the camera grid (N1/2, N2/2).
    #[arg(long)]
    centre: bool,
    /// Overwrite existing files.
    #[arg(long)]
    force: bool,
    /// Print what was written as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_at(s: &str) -> std::result::Result<[usize; 2], String> {
    let bad = || format!("'{s}' must be R,C (camera row and column)");
    let (r, c) = s.split_once(',').ok_or_else(bad)?;
    Ok([
        r.trim().parse().map_err(|_| bad())?,
        c.trim().parse().map_err(|_| bad())?,
    ])
}

/// Opens a light field spec with a spinner on stderr.
pub fn load(spec: &str) -> Result<LightField> {
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message(format!("loading {spec}"));
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    let r = if spec.ends_with(".lfw") {
        let path = std::path::Path::new(spec);
        std::fs::read(path)
            .map_err(|e| Error::io(path, e))
            .and_then(|b| lfw::decode::Decoder::new(&b)?.decode_field())
    } else {
        field::open(spec)
    };
    pb.finish_and_clear();
    r
}

#[derive(serde::Serialize)]
struct Report {
    output: PathBuf,
    views: usize,
    dims: [usize; 4],
}

/// Runs `lfw view`.
pub fn run(a: Args) -> Result<()> {
    let single = a.at.is_some() || a.centre;
    if single {
        if a.output.extension().and_then(|e| e.to_str()) != Some("png") {
            return Err(Error::param(format!(
                "output {} must end in .png for a single view",
                a.output.display()
            )));
        }
        util::check_output(&a.output, a.force)?;
    }
    if single && a.input.ends_with(".lfw") {
        return one_view_of_stream(&a);
    }
    let lf = load(&a.input)?;
    let d = lf.dims();
    let views = if single {
        let [r, c] = a.at.unwrap_or([d[0] / 2, d[1] / 2]);
        util::write_atomic(&a.output, a.force, |w| {
            field::views::encode_view(&lf, r, c, w)
        })?;
        1
    } else {
        let pb = util::progress((d[0] * d[1]) as u64, "writing views");
        field::views::export_views_with(&lf, &a.output, a.force, &|n| pb.inc(n))?;
        pb.finish_and_clear();
        d[0] * d[1]
    };
    report(
        Report {
            output: a.output,
            views,
            dims: d,
        },
        a.json,
    )
}

/// One view of a `.lfw` stream, decoded alone: only the code-blocks whose
/// coefficients reach that view are read (a version 2 stream's local
/// inverse, `Decoder::decode_region`).
fn one_view_of_stream(a: &Args) -> Result<()> {
    let path = std::path::Path::new(&a.input);
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message(format!("decoding one view of {}", a.input));
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    let dec = lfw::decode::Decoder::new(&bytes)?;
    let d = dec.header().dims;
    let [r, c] = a.at.unwrap_or([d[0] / 2, d[1] / 2]);
    if r >= d[0] || c >= d[1] {
        pb.finish_and_clear();
        return Err(Error::param(format!(
            "view {r},{c} outside the {}x{} camera grid",
            d[0], d[1]
        )));
    }
    let view = dec.decode_region([r, c, 0, 0], [r + 1, c + 1, d[2], d[3]]);
    pb.finish_and_clear();
    let view = view?;
    util::write_atomic(&a.output, a.force, |w| {
        field::views::encode_view(&view, 0, 0, w)
    })?;
    report(
        Report {
            output: a.output.clone(),
            views: 1,
            dims: d,
        },
        a.json,
    )
}

fn report(report: Report, json: bool) -> Result<()> {
    let d = report.dims;
    if json {
        return util::print_json(&report);
    }
    outln!(
        "wrote {} view(s) of {}x{} pixels to {}",
        report.views,
        d[3],
        d[2],
        report.output.display()
    )?;
    Ok(())
}
