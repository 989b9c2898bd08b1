//! Deadzone uniform scalar quantiser and step search.
//!
//! `q = sign(c) * floor(|c| / step)`: the zero bin is `(-step, step)`, twice
//! as wide as the others (the deadzone). A nonzero index reconstructs at
//! `sign(q) * (|q| + offset) * step`, with the reconstruction offset
//! recorded in the stream header (lfw §3, default [`DEFAULT_OFFSET`]).
//! Every coefficient is then off by less than one step, and since the lossy
//! colour and wavelet transforms are orthonormal the mean squared error of
//! the reconstruction is below `step^2` (before the final rounding to integer
//! samples).

/// Default reconstruction offset: a little below the bin centre (0.5),
/// because wavelet details are peaked around zero.
pub const DEFAULT_OFFSET: f32 = 0.375;

/// Largest quantisation index magnitude (keeps every index in a 5-byte varint
/// and every sum in `i64`).
pub const MAX_INDEX: i32 = 1 << 30;

/// A deadzone uniform scalar quantiser.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantiser {
    /// Bin width, > 0.
    pub step: f32,
    /// Reconstruction offset within a bin, in `[0, 1)`.
    pub offset: f32,
}

impl Quantiser {
    /// A quantiser with the default offset.
    pub fn new(step: f32) -> Self {
        Quantiser {
            step,
            offset: DEFAULT_OFFSET,
        }
    }

    /// The index of coefficient `c`.
    #[inline]
    pub fn quantise(&self, c: f32) -> i32 {
        let q = (c.abs() / self.step).floor();
        let q = if q >= MAX_INDEX as f32 {
            MAX_INDEX
        } else {
            q as i32
        };
        if c < 0.0 {
            -q
        } else {
            q
        }
    }

    /// [`quantise`](Self::quantise) with `inv = 1 / step` precomputed: a
    /// multiply instead of a divide (it may differ from the divide by one
    /// bin for values within an ulp of a bin edge; only the encoder uses it).
    #[inline]
    pub fn quantise_with_inverse(&self, c: f32, inv: f32) -> i32 {
        // Truncation of a non-negative value is the floor; `as` saturates.
        let q = ((c.abs() * inv) as i32).min(MAX_INDEX);
        if c < 0.0 {
            -q
        } else {
            q
        }
    }

    /// The reconstruction of index `q`.
    #[inline]
    pub fn dequantise(&self, q: i32) -> f32 {
        match q {
            0 => 0.0,
            q if q > 0 => (q as f32 + self.offset) * self.step,
            q => (q as f32 - self.offset) * self.step,
        }
    }

    /// Squared error of quantising then reconstructing `c`.
    #[inline]
    pub fn sq_error(&self, c: f32) -> f64 {
        let e = (c - self.dequantise(self.quantise(c))) as f64;
        e * e
    }
}

/// The step for `--quality Q` (1..=100) on data whose peak value is `peak`:
/// `step = peak / 255 * 0.5 * 2^((100 - Q) / 11)`, so Q = 100 gives step 0.5
/// (for 8-bit data, near lossless), Q = 67 about 4, Q = 34 about 32 and
/// Q = 1 about 256; every 11 points of quality halve the step.
pub fn quality_to_step(quality: u8, peak: f64) -> f32 {
    let q = quality.clamp(1, 100) as f64;
    (peak / 255.0 * 0.5 * 2f64.powf((100.0 - q) / 11.0)) as f32
}

/// Bisection on `log(step)` over `[lo, hi]` for a measure that decreases
/// as the step grows (bytes, PSNR), `iters` halvings of the bracket.
///
/// With `at_least`, finds the coarsest step whose measure is `>= target`
/// (a PSNR target); otherwise the finest step whose measure is `<= target`
/// (a size target). Returns the step and its measure; when no tried step
/// meets the target, the tried step closest to meeting it.
pub fn search_step(
    lo: f32,
    hi: f32,
    iters: usize,
    target: f64,
    at_least: bool,
    mut measure: impl FnMut(f32) -> crate::Result<f64>,
) -> crate::Result<(f32, f64)> {
    let (mut a, mut b) = ((lo as f64).ln(), (hi as f64).ln());
    let mut best: Option<(f32, f64)> = None;
    let mut fallback: Option<(f32, f64)> = None;
    for _ in 0..iters {
        let m = 0.5 * (a + b);
        let step = m.exp() as f32;
        let v = measure(step)?;
        let ok = if at_least { v >= target } else { v <= target };
        // Meeting the target, a PSNR search goes coarser and a size search finer.
        if ok == at_least {
            a = m;
        } else {
            b = m;
        }
        if ok {
            let better = match best {
                None => true,
                Some((s, _)) => (step > s) == at_least,
            };
            if better {
                best = Some((step, v));
            }
        } else {
            let closer = match fallback {
                None => true,
                Some((_, f)) => (v > f) == at_least,
            };
            if closer {
                fallback = Some((step, v));
            }
        }
    }
    best.or(fallback)
        .ok_or_else(|| crate::Error::param("step search needs at least one iteration"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadzone_bins_and_reconstruction() {
        let q = Quantiser {
            step: 2.0,
            offset: 0.5,
        };
        // Hand-computed: |c| < 2 -> 0; [2,4) -> 1 -> 3.0; [4,6) -> 2 -> 5.0.
        assert_eq!(q.quantise(1.99), 0);
        assert_eq!(q.quantise(-1.99), 0);
        assert_eq!(q.quantise(2.0), 1);
        assert_eq!(q.quantise(-5.5), -2);
        assert_eq!(q.dequantise(1), 3.0);
        assert_eq!(q.dequantise(-2), -5.0);
        assert_eq!(q.dequantise(0), 0.0);
        for i in -1000..1000 {
            let c = i as f32 * 0.0137;
            assert!(q.sq_error(c) < 4.0);
        }
        assert_eq!(q.quantise(1e30), MAX_INDEX);
    }

    #[test]
    fn quality_mapping_is_monotone_and_anchored() {
        assert!((quality_to_step(100, 255.0) - 0.5).abs() < 1e-6);
        assert!((quality_to_step(1, 255.0) - 256.0).abs() < 1e-3);
        for q in 1..100u8 {
            assert!(quality_to_step(q, 255.0) > quality_to_step(q + 1, 255.0));
        }
    }

    #[test]
    fn search_finds_the_coarsest_step_meeting_a_target() {
        // measure = 1000 / step: ">= 10" holds for step <= 100, so the
        // coarsest such step is 100; "<= 10" holds for step >= 100.
        let f = |s: f32| Ok(1000.0 / s as f64);
        let (s, v) = search_step(0.01, 10000.0, 40, 10.0, true, f).unwrap();
        assert!((s - 100.0).abs() < 0.01 && s <= 100.0, "{s}");
        assert!(v >= 10.0);
        let (s, v) = search_step(0.01, 10000.0, 40, 10.0, false, f).unwrap();
        assert!((s - 100.0).abs() < 0.01 && s >= 100.0, "{s}");
        assert!(v <= 10.0);
        // Unreachable target: the closest step tried.
        let (s, _) = search_step(0.01, 10000.0, 20, 1e9, true, f).unwrap();
        assert!(s < 0.02, "{s}");
    }
}
