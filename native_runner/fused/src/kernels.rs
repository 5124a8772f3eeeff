//! The numerical pieces of one training step: a row-major sgemm over the `gemm` crate, bias
//! rows and sums, LayerNorm, exact GELU and Mish with their derivatives, an `exp` that the
//! compiler vectorises, and the dropout masks' random bits.

/// `c[m×n] (+)= a · b` in row-major storage. With `a_transposed`, `a` is stored `[k×m]`; with
/// `b_transposed`, `b` is stored `[n×k]`. `accumulate` adds to `c` instead of overwriting it.
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    c: &mut [f32],
    a: &[f32],
    b: &[f32],
    (m, n, k): (usize, usize, usize),
    a_transposed: bool,
    b_transposed: bool,
    accumulate: bool,
) {
    assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= k * n, "matmul operands too short");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return;
    }
    let (a_col, a_row) = if a_transposed { (m as isize, 1) } else { (1, k as isize) };
    let (b_col, b_row) = if b_transposed { (k as isize, 1) } else { (1, n as isize) };
    // SAFETY: the strides above address exactly the m×k, k×n and m×n elements whose presence
    // the assert checked, and `c` does not alias `a` or `b` (distinct borrows).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_col,
            a_row,
            b.as_ptr(),
            b_col,
            b_row,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Every row of `out` (rows of `bias.len()`) set to `bias`.
#[inline(always)]
pub fn fill_rows(out: &mut [f32], bias: &[f32]) {
    for row in out.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

/// `sum[j] += Σ_i x[i][j]` over rows of `sum.len()`.
#[inline(always)]
pub fn add_column_sums(sum: &mut [f32], x: &[f32]) {
    for row in x.chunks_exact(sum.len()) {
        for (s, v) in sum.iter_mut().zip(row) {
            *s += v;
        }
    }
}

/// `out = (x − mean) / sqrt(var + ε) · γ + β` per row, keeping each row's mean and 1/σ.
#[inline(always)]
pub fn layer_norm(
    out: &mut [f32],
    mean: &mut [f32],
    rstd: &mut [f32],
    x: &[f32],
    (gamma, beta): (&[f32], &[f32]),
    epsilon: f32,
) {
    let d = gamma.len();
    for (((row, out), mu), rs) in
        x.chunks_exact(d).zip(out.chunks_exact_mut(d)).zip(mean.iter_mut()).zip(rstd.iter_mut())
    {
        let m = row.iter().sum::<f32>() / d as f32;
        let var = row.iter().map(|v| (v - m) * (v - m)).sum::<f32>() / d as f32;
        let r = 1.0 / (var + epsilon).sqrt();
        for (((o, v), g), b) in out.iter_mut().zip(row).zip(gamma).zip(beta) {
            *o = (v - m) * r * g + b;
        }
        *mu = m;
        *rs = r;
    }
}

/// The backward of [`layer_norm`]: `dx += ∂L/∂x`, `dgamma += Σ dy·x̂`, `dbeta += Σ dy`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn layer_norm_backward(
    dx: &mut [f32],
    dgamma: &mut [f32],
    dbeta: &mut [f32],
    dy: &[f32],
    x: &[f32],
    mean: &[f32],
    rstd: &[f32],
    gamma: &[f32],
) {
    let d = gamma.len();
    for ((((dx, dy), x), m), r) in
        dx.chunks_exact_mut(d).zip(dy.chunks_exact(d)).zip(x.chunks_exact(d)).zip(mean).zip(rstd)
    {
        let (mut sum_g, mut sum_gx) = (0.0f32, 0.0f32);
        for j in 0..d {
            let xhat = (x[j] - m) * r;
            let g = dy[j] * gamma[j];
            sum_g += g;
            sum_gx += g * xhat;
            dgamma[j] += dy[j] * xhat;
            dbeta[j] += dy[j];
        }
        let (mean_g, mean_gx) = (sum_g / d as f32, sum_gx / d as f32);
        for j in 0..d {
            let xhat = (x[j] - m) * r;
            dx[j] += r * (dy[j] * gamma[j] - mean_g - xhat * mean_gx);
        }
    }
}

/// e^x for f32 in arithmetic and bit operations only, so loops over it vectorise: x = n ln2 + r
/// with |r| ≤ ln2/2, e^r by its Taylor polynomial to r⁶ (relative error below 2e-7), 2^n in
/// the exponent bits. Inputs below −87 give 0 (as expf underflows), above 88 saturate.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    // Adding and taking away 1.5·2²³ rounds to the nearest integer without a libm call.
    const ROUND: f32 = 12_582_912.0;
    let n = (x * std::f32::consts::LOG2_E + ROUND) - ROUND;
    // ln 2 split in two so n·ln2 is exact in its first part.
    let r = x - n * 0.693_145_75 - n * 1.428_606_8e-6;
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    let y = p * scale;
    if x <= -87.0 {
        0.0
    } else {
        y
    }
}

const FRAC_1_SQRT_2: f32 = std::f32::consts::FRAC_1_SQRT_2;
/// 1/sqrt(2π)
const INV_SQRT_2PI: f32 = 0.398_942_3;

/// erf(x) by Abramowitz & Stegun 7.1.26 (absolute error below 1.5e-7).
#[inline(always)]
pub fn erf(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = t * (0.254_829_6 + t * (-0.284_496_74 + t * (1.421_413_7 + t * (-1.453_152 + t * 1.061_405_4))));
    let y = 1.0 - poly * exp(-a * a);
    y.copysign(x)
}

/// The exact GELU, x·Φ(x) = x/2 · (1 + erf(x/√2)) (burn's and torch's default).
#[inline(always)]
pub fn gelu(x: f32) -> f32 {
    0.5 * x * (1.0 + erf(x * FRAC_1_SQRT_2))
}

/// d GELU / dx = Φ(x) + x φ(x).
#[inline(always)]
pub fn gelu_derivative(x: f32) -> f32 {
    0.5 * (1.0 + erf(x * FRAC_1_SQRT_2)) + x * INV_SQRT_2PI * exp(-0.5 * x * x)
}

/// tanh(softplus(x)) = n(n + 2) / (n(n + 2) + 2) with n = e^x (1 for large x).
#[inline(always)]
fn tanh_softplus(x: f32) -> f32 {
    if x > 20.0 {
        return 1.0;
    }
    let n = exp(x);
    let m = n * (n + 2.0);
    m / (m + 2.0)
}

/// Mish, x · tanh(softplus(x)).
#[inline(always)]
pub fn mish(x: f32) -> f32 {
    x * tanh_softplus(x)
}

/// d Mish / dx = tanh(sp(x)) + x · (1 − tanh²(sp(x))) · σ(x).
#[inline(always)]
pub fn mish_derivative(x: f32) -> f32 {
    let t = tanh_softplus(x);
    let sigmoid = 1.0 / (1.0 + exp(-x));
    t + x * (1.0 - t * t) * sigmoid
}

/// The random bits of dropout masks: wyrand, seeded per (step, site, sample) so a sample's
/// masks do not depend on how the batch is split across threads.
pub struct MaskRng(u64);

impl MaskRng {
    pub fn new(step_seed: u64, site: u64, sample: u64) -> Self {
        let mut state =
            step_seed ^ site.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ sample.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        // One splitmix64 round spreads the nearby seeds.
        state = (state ^ (state >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        state = (state ^ (state >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        MaskRng(state ^ (state >> 31))
    }

    #[inline(always)]
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0xA076_1D64_78BD_642F);
        let t = (self.0 as u128).wrapping_mul((self.0 ^ 0xE703_7ED1_A0B4_28DB) as u128);
        ((t >> 64) ^ t) as u64
    }

    /// `keep[i]` = 1 with probability `keep_probability` (in steps of 2⁻¹⁶), else 0.
    #[inline(always)]
    pub fn fill(&mut self, keep: &mut [u8], keep_probability: f32) {
        if keep_probability >= 1.0 {
            keep.fill(1);
            return;
        }
        let threshold = (keep_probability * 65536.0).round() as u64;
        for chunk in keep.chunks_mut(4) {
            let bits = self.next();
            for (i, k) in chunk.iter_mut().enumerate() {
                *k = (((bits >> (16 * i)) & 0xFFFF) < threshold) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_and_erf_match_the_standard_library_to_float_precision() {
        for i in -2000..=2000 {
            let x = i as f32 * 0.04;
            let (want, got) = (x.exp(), exp(x));
            assert!((got - want).abs() <= 3e-7 * want, "exp({x}) = {got}, want {want}");
        }
        assert_eq!(exp(-100.0), 0.0);
        // erf(0.5), erf(1), erf(2) from tables.
        for (x, want) in [(0.5f32, 0.520_499_9f32), (1.0, 0.842_700_8), (2.0, 0.995_322_3), (-1.0, -0.842_700_8)] {
            assert!((erf(x) - want).abs() < 2e-7, "erf({x}) = {}", erf(x));
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        for i in -60..=60 {
            let x = i as f64 * 0.1;
            let h = 1e-3f32;
            let xf = x as f32;
            let fd_gelu = (gelu(xf + h) - gelu(xf - h)) / (2.0 * h);
            assert!((fd_gelu - gelu_derivative(xf)).abs() < 2e-3, "gelu' at {x}");
            let fd_mish = (mish(xf + h) - mish(xf - h)) / (2.0 * h);
            assert!((fd_mish - mish_derivative(xf)).abs() < 2e-3, "mish' at {x}");
        }
    }

    #[test]
    fn layer_norm_backward_matches_finite_differences() {
        let d = 6;
        let x: Vec<f32> = (0..2 * d).map(|i| ((i * 7 % 5) as f32 - 2.0) * 0.3 + i as f32 * 0.01).collect();
        let gamma: Vec<f32> = (0..d).map(|i| 1.0 + i as f32 * 0.1).collect();
        let beta = vec![0.05; d];
        let weights: Vec<f32> = (0..2 * d).map(|i| (i as f32 * 0.37).sin()).collect();
        let loss = |x: &[f32]| {
            let (mut out, mut m, mut r) = (vec![0.0; 2 * d], vec![0.0; 2], vec![0.0; 2]);
            layer_norm(&mut out, &mut m, &mut r, x, (&gamma, &beta), 1e-5);
            out.iter().zip(&weights).map(|(o, w)| (o * w) as f64).sum::<f64>()
        };
        let (mut out, mut m, mut r) = (vec![0.0; 2 * d], vec![0.0; 2], vec![0.0; 2]);
        layer_norm(&mut out, &mut m, &mut r, &x, (&gamma, &beta), 1e-5);
        let (mut dx, mut dg, mut db) = (vec![0.0; 2 * d], vec![0.0; d], vec![0.0; d]);
        layer_norm_backward(&mut dx, &mut dg, &mut db, &weights, &x, &m, &r, &gamma);
        for i in 0..2 * d {
            let mut plus = x.clone();
            plus[i] += 1e-3;
            let mut minus = x.clone();
            minus[i] -= 1e-3;
            let fd = (loss(&plus) - loss(&minus)) / 2e-3;
            assert!((fd as f32 - dx[i]).abs() < 2e-3, "dx[{i}]: {fd} vs {}", dx[i]);
        }
    }

    #[test]
    fn masks_keep_the_asked_share_and_depend_only_on_their_seed() {
        let mut keep = vec![0u8; 100_000];
        MaskRng::new(1, 2, 3).fill(&mut keep, 0.7);
        let share = keep.iter().map(|&k| k as f64).sum::<f64>() / keep.len() as f64;
        assert!((share - 0.7).abs() < 0.01, "kept {share}");
        let mut again = vec![0u8; 100_000];
        MaskRng::new(1, 2, 3).fill(&mut again, 0.7);
        assert_eq!(keep, again);
        MaskRng::new(1, 2, 4).fill(&mut again, 0.7);
        assert_ne!(keep, again);
    }

    #[test]
    fn matmul_handles_each_transposition() {
        // a = [[1, 2, 3], [4, 5, 6]] (2×3), b = [[1, 0], [0, 1], [1, 1]] (3×2): a·b = [[4, 5], [10, 11]].
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let a_t = [1.0, 4.0, 2.0, 5.0, 3.0, 6.0];
        let b = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        let b_t = [1.0, 0.0, 1.0, 0.0, 1.0, 1.0];
        for (a, at) in [(&a, false), (&a_t, true)] {
            for (b, bt) in [(&b, false), (&b_t, true)] {
                let mut c = [1.0; 4];
                matmul(&mut c, a, b, (2, 2, 3), at, bt, false);
                assert_eq!(c, [4.0, 5.0, 10.0, 11.0]);
                matmul(&mut c, a, b, (2, 2, 3), at, bt, true);
                assert_eq!(c, [8.0, 10.0, 20.0, 22.0]);
            }
        }
    }
}
