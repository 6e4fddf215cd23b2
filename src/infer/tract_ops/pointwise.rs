//! 1 × 1 f32 convolutions (stride 1, unpadded, one group), the MediaPipe networks' other half:
//! the face mesh's 22 hold 24.9 M of its 35 M multiply-adds, BlazeFace's 48 hold 81 M. tract's
//! declutter turns each into a matrix product that packs its activations every run (the face
//! mesh's ran at ~9 G/s, 2.7 of its 5.7 ms; docs/PERFORMANCE.md). Here the output is computed
//! straight from the NCHW planes: per block of pixels and of four output channels, each input
//! channel's pixels times the four weights, added in channel order (AVX-512 32 pixels at a
//! time, AVX2 + FMA sixteen, where the CPU has them, else slice loops that vectorise). Swapped in before the
//! declutter pass, while the node is still a convolution.

use std::sync::Arc;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::{args_1, as_op, op_as_typed_op, op_out_of_plan};

/// Output channels one block covers.
const ROWS: usize = 4;

/// Replaces by [`Pointwise1x1`] every convolution it covers. Returns how many.
pub(super) fn swap_pointwise(model: &mut TypedModel) -> TractResult<usize> {
    if Kernel::here().is_none() {
        return Ok(0);
    }
    super::swap_each(model, pointwise)
}

/// The [`Pointwise1x1`] that computes what `node` does, when there is one.
fn pointwise(model: &TypedModel, node: &TypedNode) -> TractResult<Option<Pointwise1x1>> {
    let Some(conv) = super::const_conv(model, node)? else {
        return Ok(None);
    };
    if conv.group != 1 || conv.kernel != [1, 1] || conv.strides != [1, 1] || conv.pads != [0; 4] {
        return Ok(None);
    }
    Ok(Pointwise1x1::new(conv.image, &conv.weights, &conv.bias))
}

/// The op: weights in blocks of four output channels, `[block][c_in][4]` (the last block
/// padded with zeros).
#[derive(Clone)]
pub(super) struct Pointwise1x1 {
    c_in: usize,
    c_out: usize,
    pixels: usize,
    /// The input's `[h, w]`, for tract's facts.
    hw: [usize; 2],
    blocks: Arc<Vec<f32>>,
    bias: Arc<Vec<f32>>,
}

impl std::fmt::Debug for Pointwise1x1 {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "Pointwise1x1({} → {} channels, {:?})",
            self.c_in, self.c_out, self.hw
        )
    }
}

impl PartialEq for Pointwise1x1 {
    fn eq(&self, other: &Self) -> bool {
        self.hw == other.hw && Arc::ptr_eq(&self.blocks, &other.blocks)
    }
}
impl Eq for Pointwise1x1 {}

impl Pointwise1x1 {
    /// An input `[c_in, h, w]`, `weights` `[c_out, c_in]`, `bias` one per output channel;
    /// `None` when they disagree.
    fn new([c_in, h, w]: [usize; 3], weights: &[f32], bias: &[f32]) -> Option<Self> {
        let (c_out, pixels) = (bias.len(), h * w);
        if c_in == 0 || c_out == 0 || pixels == 0 || weights.len() != c_out * c_in {
            return None;
        }
        let mut blocks = vec![0.0; c_out.div_ceil(ROWS) * c_in * ROWS];
        for (co, row) in weights.chunks_exact(c_in).enumerate() {
            for (ci, &v) in row.iter().enumerate() {
                blocks[((co / ROWS) * c_in + ci) * ROWS + co % ROWS] = v;
            }
        }
        Some(Self {
            c_in,
            c_out,
            pixels,
            hw: [h, w],
            blocks: Arc::new(blocks),
            bias: Arc::new(bias.to_vec()),
        })
    }

    /// The input `[c_in, h, w]` and output `[c_out, h, w]` of one image.
    fn image_dims(&self) -> ([usize; 3], [usize; 3]) {
        let [h, w] = self.hw;
        ([self.c_in, h, w], [self.c_out, h, w])
    }

    /// One `[c_in, h, w]` image into `[c_out, h, w]`.
    fn convolve(&self, input: &[f32], output: &mut [f32]) -> TractResult<()> {
        let kernel = Kernel::here().unwrap_or(Kernel::Portable);
        self.convolve_on(kernel, input, output);
        Ok(())
    }

    /// Pixel blocks outside, channel blocks inside: a pixel block's input (16 values a
    /// channel) stays in L1 while every output channel reads it.
    fn convolve_on(&self, kernel: Kernel, input: &[f32], output: &mut [f32]) {
        let n = self.pixels;
        let blocks = self.blocks.chunks_exact(self.c_in * ROWS);
        let pixels = kernel.pixels();
        for p0 in (0..n).step_by(pixels) {
            let len = pixels.min(n - p0);
            for (block, weights) in blocks.clone().enumerate() {
                let co = block * ROWS;
                let bias = &self.bias[co..(co + ROWS).min(self.c_out)];
                kernel.run(input, [p0, len], weights, bias, &mut output[co * n..]);
            }
        }
    }
}

/// One block: `out[r · n + p0 + x] = bias[r] + Σ_ci weights[ci][r] · input[ci · n + p0 + x]`
/// for each of `bias.len()` rows and `x < len` (`n` the pixels of a plane), the channels in
/// order.
#[derive(Debug, Clone, Copy)]
enum Kernel {
    #[cfg(target_arch = "x86_64")]
    Avx512,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// Slice loops that vectorise on every target (NEON on the board); tests only on x86-64.
    Portable,
}

impl Kernel {
    /// The kernel this CPU runs, where one beats tract's packed product: AVX-512 or AVX2 + FMA
    /// on x86-64. Elsewhere (the ARM board) tract's own NEON product stays until a NEON kernel
    /// is measured.
    fn here() -> Option<Self> {
        Self::all_here().last().copied()
    }

    /// Every kernel of ours this CPU runs, the fastest last (the tests run each).
    fn all_here() -> Vec<Self> {
        #[cfg(target_arch = "x86_64")]
        {
            let mut kernels = Vec::new();
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                kernels.push(Kernel::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                kernels.push(Kernel::Avx512);
            }
            kernels
        }
        #[cfg(not(target_arch = "x86_64"))]
        Vec::new()
    }

    /// Pixels one block covers: two registers.
    fn pixels(self) -> usize {
        match self {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => 32,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => 16,
            Kernel::Portable => 16,
        }
    }

    #[inline]
    fn run(self, input: &[f32], [p0, len]: [usize; 2], weights: &[f32], bias: &[f32], out: &mut [f32]) {
        let c_in = weights.len() / ROWS;
        let n = input.len() / c_in;
        let rows = bias.len();
        assert!(
            len <= self.pixels()
                && p0 + len <= n
                && (1..=ROWS).contains(&rows)
                && out.len() >= (rows - 1) * n + p0 + len,
            "a block inside the input and the output"
        );
        match self {
            // Safety: AVX2 and FMA present (`here`); the block lies inside the input and the
            // output (above).
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => unsafe { avx2_block(input, [n, p0, len], weights, bias, out) },
            // Safety: AVX-512 F present (`all_here`); the block as above.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => unsafe { avx512_block(input, [n, p0, len], weights, bias, out) },
            Kernel::Portable => {
                for (r, &b) in bias.iter().enumerate() {
                    let o = &mut out[r * n + p0..][..len];
                    o.fill(b);
                    for (ci, w) in weights.chunks_exact(ROWS).enumerate() {
                        for (o, &v) in o.iter_mut().zip(&input[ci * n + p0..][..len]) {
                            *o += w[r] * v;
                        }
                    }
                }
            }
        }
    }
}

/// # Safety
/// AVX2 and FMA present; `p0 + len ≤ n`, `len ≤ 16`, `input` holds `weights.len() / 4` planes
/// of `n`, `out` holds `bias.len() ≤ 4` of them (the last up to `p0 + len`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn avx2_block(
    input: &[f32],
    [n, p0, len]: [usize; 3],
    weights: &[f32],
    bias: &[f32],
    out: &mut [f32],
) {
    use std::arch::x86_64::*;
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let masks = [
        _mm256_cmpgt_epi32(_mm256_set1_epi32(len.min(8) as i32), lane),
        _mm256_cmpgt_epi32(_mm256_set1_epi32(len.saturating_sub(8) as i32), lane),
    ];
    // Masked loads and stores past the block's end, `wrapping_add`: see `depthwise::avx2_row`
    // (plain loads and `add` carry precondition checks in our build); the planes and weights
    // by iterators, so the loop has no index arithmetic to check either. Safety (all below):
    // every load is of a plane at pixels `p0..p0 + len` (masked past `len`), every store of row
    // `r < bias.len()` of `out` at the same pixels.
    unsafe {
        let mut acc = [[_mm256_setzero_ps(); 2]; ROWS];
        for (acc, &b) in acc.iter_mut().zip(bias) {
            *acc = [_mm256_set1_ps(b); 2];
        }
        for (w, plane) in weights.chunks_exact(ROWS).zip(input.chunks_exact(n)) {
            let p = plane.as_ptr().wrapping_add(p0);
            let x = [
                _mm256_maskload_ps(p, masks[0]),
                _mm256_maskload_ps(p.wrapping_add(8), masks[1]),
            ];
            for (acc, &w) in acc.iter_mut().zip(w) {
                let b = _mm256_set1_ps(w);
                acc[0] = _mm256_fmadd_ps(b, x[0], acc[0]);
                acc[1] = _mm256_fmadd_ps(b, x[1], acc[1]);
            }
        }
        let dst = out.as_mut_ptr().wrapping_add(p0);
        for (r, acc) in acc.iter().enumerate().take(bias.len()) {
            let row = dst.wrapping_add(r * n);
            if len == 16 {
                _mm256_storeu_ps(row, acc[0]);
                _mm256_storeu_ps(row.wrapping_add(8), acc[1]);
            } else {
                _mm256_maskstore_ps(row, masks[0], acc[0]);
                _mm256_maskstore_ps(row.wrapping_add(8), masks[1], acc[1]);
            }
        }
    }
}

/// [`avx2_block`] 32 pixels wide in AVX-512 registers, the tail by mask registers; the same
/// products in the same order, so the same values. Face mesh's 22: 0.75 → 0.41 ms on one Zen 5
/// thread.
///
/// # Safety
/// AVX-512 F present; `p0 + len ≤ n`, `len ≤ 32`, `input` holds `weights.len() / 4` planes of
/// `n`, `out` holds `bias.len() ≤ 4` of them (the last up to `p0 + len`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512_block(
    input: &[f32],
    [n, p0, len]: [usize; 3],
    weights: &[f32],
    bias: &[f32],
    out: &mut [f32],
) {
    use std::arch::x86_64::*;
    let mask = |lanes: usize| (u32::MAX.checked_shr(32 - lanes.min(16) as u32).unwrap_or(0)) as __mmask16;
    let masks = [mask(len), mask(len.saturating_sub(16))];
    // As in `avx2_block`: masked loads and stores past the block's end (masked lanes are
    // neither read nor written), `wrapping_add`, planes and weights by iterators. Safety (all
    // below): every load is of a plane at pixels `p0..p0 + len`, every store of row
    // `r < bias.len()` of `out` at the same pixels.
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); 2]; ROWS];
        for (acc, &b) in acc.iter_mut().zip(bias) {
            *acc = [_mm512_set1_ps(b); 2];
        }
        for (w, plane) in weights.chunks_exact(ROWS).zip(input.chunks_exact(n)) {
            let p = plane.as_ptr().wrapping_add(p0);
            let x = [
                _mm512_maskz_loadu_ps(masks[0], p),
                _mm512_maskz_loadu_ps(masks[1], p.wrapping_add(16)),
            ];
            for (acc, &w) in acc.iter_mut().zip(w) {
                let b = _mm512_set1_ps(w);
                acc[0] = _mm512_fmadd_ps(b, x[0], acc[0]);
                acc[1] = _mm512_fmadd_ps(b, x[1], acc[1]);
            }
        }
        let dst = out.as_mut_ptr().wrapping_add(p0);
        for (r, acc) in acc.iter().enumerate().take(bias.len()) {
            let row = dst.wrapping_add(r * n);
            _mm512_mask_storeu_ps(row, masks[0], acc[0]);
            _mm512_mask_storeu_ps(row.wrapping_add(16), masks[1], acc[1]);
        }
    }
}

// Safety: `convolve` writes every value of each image's output (every channel's pixels, block
// by block).
super::image_convolution_op!(Pointwise1x1, "Pointwise1x1");

#[cfg(test)]
mod tests {
    use super::super::testing::{assert_close, uniform};
    use super::*;

    /// The convolution as its definition says, in plain loops.
    fn reference(c_in: usize, n: usize, input: &[f32], weights: &[f32], bias: &[f32]) -> Vec<f32> {
        let mut out = vec![0f32; bias.len() * n];
        for (co, &b) in bias.iter().enumerate() {
            for p in 0..n {
                let sum: f64 = (0..c_in)
                    .map(|ci| f64::from(weights[co * c_in + ci]) * f64::from(input[ci * n + p]))
                    .sum();
                out[co * n + p] = (sum + f64::from(b)) as f32;
            }
        }
        out
    }

    /// Whole blocks, a pixel tail, channel counts that are not whole blocks, a single pixel:
    /// each within f32 rounding of the definition on every kernel this CPU runs.
    #[test]
    fn pointwise_convolutions_give_the_definitions_values() {
        let mut rng = crate::rng::SplitMix64::new(9);
        for (c_in, c_out, n) in [
            (16, 16, 64),
            (32, 64, 37),
            (5, 6, 16),
            (128, 32, 9),
            (3, 1, 1),
            (8, 4, 50),
        ] {
            let mut random = |k: usize| uniform(&mut rng, k);
            let (input, weights, bias) = (random(c_in * n), random(c_out * c_in), random(c_out));
            let op = Pointwise1x1::new([c_in, 1, n], &weights, &bias).unwrap();
            let expected = reference(c_in, n, &input, &weights, &bias);
            let kernels = [Kernel::Portable].into_iter().chain(Kernel::all_here());
            for kernel in kernels {
                let mut got = vec![f32::NAN; c_out * n];
                op.convolve_on(kernel, &input, &mut got);
                assert_close(
                    &got,
                    &expected,
                    1e-4,
                    &format!("{c_in} → {c_out} × {n} on {kernel:?}"),
                );
            }
        }
    }

    #[test]
    fn shapes_that_disagree_are_refused() {
        assert!(Pointwise1x1::new([4, 3, 3], &[0.0; 8], &[0.0; 2]).is_some());
        assert!(Pointwise1x1::new([4, 3, 3], &[0.0; 7], &[0.0; 2]).is_none());
        assert!(Pointwise1x1::new([0, 3, 3], &[], &[0.0; 2]).is_none());
        assert!(Pointwise1x1::new([4, 0, 3], &[0.0; 8], &[0.0; 2]).is_none());
    }
}
