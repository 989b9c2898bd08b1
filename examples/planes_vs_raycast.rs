//! Renders the `planes` scene through a bench from a light field (nearest
//! and bilinear) and ray casts the same camera straight from the scene,
//! writing three PNGs and printing the PSNRs.
//!
//! `cargo run --release --example planes_vs_raycast -- N1,N2,N3,N4 BENCH.toml OUTDIR`
use lfw::field::Geometry;
use lfw::optics::Bench;
use lfw::render::{pixel_ray, render_u8, Aa};
use lfw::synth::{planes, sample_field, Scene};

fn save(path: &std::path::Path, px: &[u8], w: usize, h: usize) -> lfw::Result<()> {
    image::save_buffer(path, px, w as u32, h as u32, image::ColorType::Rgb8)
        .map_err(|e| lfw::Error::param(format!("{}: {e}", path.display())))
}

fn main() -> lfw::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        return Err(lfw::Error::param(
            "usage: planes_vs_raycast N1,N2,N3,N4 BENCH.toml OUTDIR",
        ));
    }
    let dims = lfw::field::parse_dims(&args[1])?;
    let bench = Bench::from_path(std::path::Path::new(&args[2]))?;
    let out = std::path::Path::new(&args[3]);
    std::fs::create_dir_all(out).map_err(|e| lfw::Error::io(out, e))?;
    let scene = planes();
    let lf = sample_field(&scene, dims, Geometry::default_for(dims))?;
    let mut fr = bench.frame()?;
    let (w, h) = (fr.width, fr.height);
    let mut cast = Vec::with_capacity(w * h * 3);
    let mut v = [0f32; 3];
    for i in 0..h {
        for j in 0..w {
            let r = pixel_ray(&fr, i, j, [0.0, 0.0]);
            scene.radiance([r.x, r.y, 0.0], [r.z, r.w, 1.0], &mut v);
            cast.extend(
                v.iter()
                    .map(|&x| (x * 255.0).round().clamp(0.0, 255.0) as u8),
            );
        }
    }
    save(&out.join("raycast.png"), &cast, w, h)?;
    for (name, aa) in [("nearest", Aa::None), ("bilinear", Aa::Bilinear)] {
        fr.aa = aa;
        let mut px = vec![0u8; w * h * 3];
        let st = render_u8(&lf, &fr, &mut px)?;
        let mse = px
            .iter()
            .zip(&cast)
            .map(|(&a, &b)| (a as f64 - b as f64).powi(2))
            .sum::<f64>()
            / px.len() as f64;
        println!(
            "{dims:?} {name:8}: PSNR vs ray cast {:.2} dB, hits {}/{}, sparse {:?}",
            lfw::metrics::psnr(mse, 255.0),
            st.hits,
            st.pixels,
            st.sparse
        );
        save(&out.join(format!("{name}.png")), &px, w, h)?;
    }
    Ok(())
}
