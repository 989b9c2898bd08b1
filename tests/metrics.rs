//! Metrics against values computed by hand (the PSNR figures below were
//! worked out separately from the differences with `10 log10(peak^2 / mse)`
//! and the BT.601 full-range matrix).
use lfw::field::{LightField, Samples};
use lfw::metrics::{self, bpp, compare, compare_with};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1.0)
}

#[test]
fn figures_of_a_small_rgb_difference() {
    // Two pixels; the first differs by (+2, -1, +4) in R, G, B.
    let a = LightField::new([1, 1, 1, 2], 3, Samples::U8(vec![10, 20, 30, 0, 0, 0])).unwrap();
    let b = LightField::new([1, 1, 1, 2], 3, Samples::U8(vec![8, 21, 26, 0, 0, 0])).unwrap();
    let m = compare(&a, &b).unwrap();
    assert_eq!(m.peak, 255.0);
    // (4 + 1 + 16) / 6 values.
    assert!(close(m.mse, 3.5));
    assert!(close(m.psnr_rgb, 42.690123165176345));
    assert_eq!(m.max_abs_error, 4.0);
    // dY = 0.299*2 - 0.587 + 0.114*4 = 0.467, dU = 1.993792, dV = 1.09344,
    // each squared over 2 pixels.
    assert!(close(m.psnr_y.unwrap(), 57.75476595399667));
    assert!(close(m.psnr_u.unwrap(), 45.14750658374025));
    assert!(close(m.psnr_v.unwrap(), 50.36520442294554));
    assert!(close(m.psnr_yuv.unwrap(), 55.25516334133323));
    // The order of the fields does not matter for squared errors.
    assert_eq!(compare(&b, &a).unwrap(), m);
}

#[test]
fn whole_field_mse_is_one_sum_not_a_mean_of_views() {
    // Two views of 1 x 2 RGB u16 pixels: view 0 is off by 1 everywhere,
    // view 1 is exact. Overall MSE 0.5 (not a mean of 96.33 dB and inf).
    let a = LightField::new([1, 2, 1, 2], 3, Samples::U16(vec![100; 12])).unwrap();
    let mut v = vec![100u16; 12];
    for x in &mut v[..6] {
        *x = 101;
    }
    let b = LightField::new([1, 2, 1, 2], 3, Samples::U16(v)).unwrap();
    let m = compare_with(&a, &b, true).unwrap();
    assert_eq!(m.peak, 65535.0);
    assert!(close(m.mse, 0.5));
    assert!(close(m.psnr_rgb, 99.3397660319448));
    let views = m.views.as_ref().unwrap();
    assert_eq!(views.len(), 2);
    assert_eq!((views[0].x1, views[0].x2, views[1].x2), (0, 0, 1));
    assert!(close(views[0].psnr_rgb, 96.32946607530499));
    assert_eq!(views[0].max_abs_error, 1.0);
    // A grey error (dR = dG = dB = 1) is pure luma: dY = 1, dU = dV = 0.
    assert!(close(views[0].psnr_y.unwrap(), 96.32946607530499));
    assert_eq!(views[1].psnr_rgb, f64::INFINITY);
    assert_eq!(views[1].max_abs_error, 0.0);
    assert!(compare(&a, &b).unwrap().views.is_none());
}

#[test]
fn identical_fields_are_infinite_psnr_in_text_and_json() {
    let a = lfw::synth::by_name("noise", Some([2, 2, 3, 3]), 1).unwrap();
    let m = compare_with(&a, &a, true).unwrap();
    assert_eq!(m.mse, 0.0);
    assert_eq!(m.max_abs_error, 0.0);
    assert_eq!(m.psnr_rgb, f64::INFINITY);
    assert_eq!(m.psnr_yuv, Some(f64::INFINITY));
    assert_eq!(format!("{}", m.psnr_rgb), "inf");
    let j: serde_json::Value = serde_json::to_value(&m).unwrap();
    assert_eq!(j["psnr_rgb"], "inf");
    assert_eq!(j["psnr_yuv"], "inf");
    assert_eq!(j["mse"], 0.0);
    assert_eq!(j["views"][3]["psnr_y"], "inf");
}

#[test]
fn gray_fields_have_no_yuv_and_float_peak_is_one() {
    let a = LightField::new([1, 1, 1, 2], 1, Samples::F32(vec![0.5, 0.25])).unwrap();
    let b = LightField::new([1, 1, 1, 2], 1, Samples::F32(vec![0.5, 0.35])).unwrap();
    let m = compare(&a, &b).unwrap();
    assert_eq!(m.peak, 1.0);
    // f32 0.25 vs 0.35: difference 0.1 to f32 precision; mse = 0.01 / 2.
    assert!((m.mse - 0.005).abs() < 1e-8);
    assert!((m.psnr_rgb - 23.010299956639813).abs() < 1e-5);
    assert!(m.psnr_y.is_none() && m.psnr_yuv.is_none());
    let j = serde_json::to_value(&m).unwrap();
    assert!(j["psnr_yuv"].is_null());
}

#[test]
fn mismatched_fields_are_errors() {
    let a = LightField::zeros([1, 1, 2, 2], 3, lfw::SampleType::U8).unwrap();
    let b = LightField::zeros([1, 1, 2, 3], 3, lfw::SampleType::U8).unwrap();
    let c = LightField::zeros([1, 1, 2, 2], 1, lfw::SampleType::U8).unwrap();
    let d = LightField::zeros([1, 1, 2, 2], 3, lfw::SampleType::U16).unwrap();
    assert!(compare(&a, &b).is_err());
    assert!(compare(&a, &c).is_err());
    assert!(compare(&a, &d).is_err());
}

#[test]
fn bpp_counts_bits_per_4d_sample() {
    // 9 * 9 * 512 * 512 = 21233664 samples; 2654208 bytes is 1 bit each.
    assert_eq!(bpp(2_654_208, [9, 9, 512, 512]), 1.0);
    assert_eq!(bpp(3, [1, 1, 2, 3]), 4.0);
    assert_eq!(metrics::psnr(0.0, 255.0), f64::INFINITY);
}
