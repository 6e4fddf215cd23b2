//! A network's first convolution: f32, stride 2 both ways, over a few input channels (the
//! image's three): ETH-XGaze's 7 × 7 to 64 channels is 118 M multiply-adds, which tract ran
//! as an im2col of 147 values a pixel and a packed product, 2.4 ms of the network's ~12 on one
//! Zen 5 thread, a third of it building the patches (docs/PERFORMANCE.md). Here each input
//! channel is padded once into a plane whose rows are split into their even and odd columns
//! (as `depthwise` does at stride 2), so that tap `kx` of 32 consecutive output columns is 32
//! consecutive values of one half; each tap then costs two loads and sixteen FMAs for eight
//! output channels × 32 pixels in AVX-512 registers. Only where the CPU has AVX-512 (on the
//! AMX host `Bf16Conv` takes these convolutions first; elsewhere tract keeps them).

use super::depthwise::split_columns;
use super::ConvGeometry as Geometry;
use std::sync::Mutex;
use tract_linalg::multithread::{current_tract_executor, Executor};
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::{args_1, as_op, op_as_typed_op, op_out_of_plan};

/// Output channels one block covers.
const ROWS: usize = 8;
/// Output pixels one block covers: two AVX-512 registers.
const PIXELS: usize = 32;
/// At most this many input channels: a stem reads an image.
const MAX_C_IN: usize = 4;
/// At most this many taps across (ETH-XGaze's stem has seven).
const MAX_K: usize = 11;

/// Replaces by [`StemConv`] every convolution it covers, where the CPU has AVX-512. How many.
pub(super) fn swap_stem_convs(model: &mut TypedModel) -> TractResult<usize> {
    if !available() {
        return Ok(0);
    }
    super::swap_each(model, stem_conv)
}

fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The [`StemConv`] that computes what `node` does, when there is one: an f32 convolution over
/// a `[n, c, h, w]` image of at most four channels with constant weights and bias, one group,
/// no dilation, stride 2 both ways, output channels in whole blocks of eight.
fn stem_conv(model: &TypedModel, node: &TypedNode) -> TractResult<Option<StemConv>> {
    let Some(conv) = super::const_conv(model, node)? else {
        return Ok(None);
    };
    let [c_in, h, w] = conv.image;
    if conv.group != 1
        || conv.strides != [2, 2]
        || c_in > MAX_C_IN
        || conv.kernel[1] > MAX_K
        || !conv.c_out.is_multiple_of(ROWS)
    {
        return Ok(None);
    }
    let geometry = Geometry {
        c_in,
        h,
        w,
        kernel: conv.kernel,
        strides: conv.strides,
        pads: conv.pads,
    };
    Ok(StemConv::new(geometry, &conv.weights, &conv.bias))
}

/// Where a stem's padded rows lie in its planes (the geometry's strides are 2).
impl Geometry {
    /// A padded row as stored: its even columns, then its odd ones (`depthwise`'s layout).
    fn row_len(&self) -> usize {
        self.padded()[1] + 1
    }

    /// Where tap `kx` of output column 0 lies in a stored row: padded column `kx` is value
    /// `kx / 2` of the even half or of the odd half.
    #[cfg(target_arch = "x86_64")]
    fn tap_start(&self, kx: usize) -> usize {
        let odd_half = self.padded()[1].div_ceil(2);
        if kx % 2 == 1 {
            odd_half + kx / 2
        } else {
            kx / 2
        }
    }
}

/// The op, weights and buffers sized at load.
#[derive(Clone)]
pub(super) struct StemConv {
    geometry: Geometry,
    c_out: usize,
    out: [usize; 2],
    /// `[block][ci][ky][kx][ROWS]`: each tap's eight weights side by side.
    weights: Arc<Vec<f32>>,
    bias: Arc<Vec<f32>>,
    /// The input's padded planes, rows split, and [`PIXELS`] values of slack past the last
    /// (a tail block's loads run past its row; those lanes are never stored).
    scratch: Arc<Mutex<Vec<f32>>>,
}

impl std::fmt::Debug for StemConv {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "StemConv({:?} → {} channels)", self.geometry, self.c_out)
    }
}

impl PartialEq for StemConv {
    fn eq(&self, other: &Self) -> bool {
        self.geometry == other.geometry && Arc::ptr_eq(&self.weights, &other.weights)
    }
}
impl Eq for StemConv {}

impl StemConv {
    /// `weights` `[c_out, c_in, kh, kw]`, `bias` one per output channel; `None` when they
    /// disagree with the geometry, it has no output, its strides are not 2 or the output channels
    /// are not whole blocks.
    fn new(geometry: Geometry, weights: &[f32], bias: &[f32]) -> Option<Self> {
        let out = geometry.output()?;
        let (c_in, [kh, kw], c_out) = (geometry.c_in, geometry.kernel, bias.len());
        let taps = c_in * kh * kw;
        if c_in == 0
            || c_out == 0
            || geometry.strides != [2, 2]
            || kw > MAX_K
            || !c_out.is_multiple_of(ROWS)
            || weights.len() != c_out * taps
        {
            return None;
        }
        let mut blocks = vec![0.0; c_out * taps];
        for (co, filter) in weights.chunks_exact(taps).enumerate() {
            for (t, &v) in filter.iter().enumerate() {
                blocks[((co / ROWS) * taps + t) * ROWS + co % ROWS] = v;
            }
        }
        let plane = geometry.padded()[0] * geometry.row_len();
        Some(Self {
            c_out,
            out,
            weights: Arc::new(blocks),
            bias: Arc::new(bias.to_vec()),
            scratch: Arc::new(Mutex::new(vec![0.0; c_in * plane + PIXELS])),
            geometry,
        })
    }

    /// The input `[c_in, h, w]` and output `[c_out, oh, ow]` of one image.
    fn image_dims(&self) -> ([usize; 3], [usize; 3]) {
        let (g, [oh, ow]) = (&self.geometry, self.out);
        ([g.c_in, g.h, g.w], [self.c_out, oh, ow])
    }

    /// One `[c_in, h, w]` image into `[c_out, oh, ow]`: the planes padded and split, then the
    /// output channel blocks in two halves side by side where the network runs on a pool.
    fn convolve(&self, input: &[f32], output: &mut [f32]) -> TractResult<()> {
        let g = &self.geometry;
        let mut scratch = self
            .scratch
            .lock()
            .map_err(|_| format_err!("StemConv scratch poisoned"))?;
        scratch.fill(0.0);
        let (row_len, [top, left, ..]) = (g.row_len(), g.pads);
        let plane_len = g.padded()[0] * row_len;
        let odd_half = g.padded()[1].div_ceil(2);
        for (values, plane) in input
            .chunks_exact(g.h * g.w)
            .zip(scratch.chunks_exact_mut(plane_len))
        {
            for (y, row) in values.chunks_exact(g.w).enumerate() {
                let stored = &mut plane[(y + top) * row_len..][..row_len];
                let (even, odd) = stored.split_at_mut(odd_half);
                split_columns(row, left, even, odd);
            }
        }
        let planes = &scratch[..];
        let blocks = self.c_out / ROWS;
        let per_block = ROWS * self.out[0] * self.out[1];
        let pool = match current_tract_executor() {
            Executor::MultiThread(pool) if pool.current_num_threads() > 1 && blocks > 1 => Some(pool),
            _ => None,
        };
        match pool {
            Some(pool) => {
                let half = blocks.div_ceil(2);
                let (out_a, out_b) = output.split_at_mut(half * per_block);
                pool.install(|| {
                    rayon::join(
                        || self.blocks(planes, 0, out_a),
                        || self.blocks(planes, half, out_b),
                    )
                });
            }
            None => self.blocks(planes, 0, output),
        }
        Ok(())
    }

    /// Output channel blocks `first..` into `out`, as many as it holds.
    fn blocks(&self, planes: &[f32], first: usize, out: &mut [f32]) {
        let taps = self.geometry.c_in * self.geometry.kernel[0] * self.geometry.kernel[1];
        let per_block = ROWS * self.out[0] * self.out[1];
        assert!(
            planes.len() >= self.geometry.c_in * self.geometry.padded()[0] * self.geometry.row_len() + PIXELS
                && (first * ROWS + out.len() / per_block * ROWS) <= self.c_out,
            "blocks inside the planes and the weights"
        );
        let weights = self.weights.chunks_exact(taps * ROWS).skip(first);
        let bias = self.bias.chunks_exact(ROWS).skip(first);
        for ((out, weights), bias) in out.chunks_exact_mut(per_block).zip(weights).zip(bias) {
            // Safety: `available` (the op is only swapped in where it is); every load lies in
            // `planes` (its slack covers a tail block's overrun, checked above), every store in
            // `out`'s block.
            #[cfg(target_arch = "x86_64")]
            unsafe {
                avx512_block(self, planes, weights, bias, out)
            };
            #[cfg(not(target_arch = "x86_64"))]
            unreachable!(
                "StemConv is only swapped in on x86-64 with AVX-512 ({out:p}, {weights:p}, {bias:p})"
            );
        }
    }
}

/// One block of [`ROWS`] output channels, every output row: `out[r][oy][ox] = bias[r] +
/// Σ_{ci, ky, kx} weights[ci][ky][kx][r] · padded[ci][2 oy + ky][2 ox + kx]`, the taps in that
/// order.
///
/// # Safety
/// AVX-512 F present; `planes` holds the op's planes plus [`PIXELS`] of slack, `weights` one
/// block's taps, `bias` [`ROWS`] values and `out` one block's `[ROWS][oh][ow]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512_block(op: &StemConv, planes: &[f32], weights: &[f32], bias: &[f32], out: &mut [f32]) {
    use std::arch::x86_64::*;
    let g = &op.geometry;
    let ([oh, ow], [kh, kw]) = (op.out, g.kernel);
    let (row_len, plane_len) = (g.row_len(), g.padded()[0] * g.row_len());
    let mask = |lanes: usize| (u32::MAX.checked_shr(32 - lanes.min(16) as u32).unwrap_or(0)) as __mmask16;
    const ALL: __mmask16 = 0xffff;
    let mut starts = [0; MAX_K];
    for (kx, start) in starts.iter_mut().enumerate().take(kw) {
        *start = g.tap_start(kx);
    }
    for oy in 0..oh {
        for ox0 in (0..ow).step_by(PIXELS) {
            let len = PIXELS.min(ow - ox0);
            let masks = [mask(len), mask(len.saturating_sub(16))];
            let mut acc = [[_mm512_setzero_ps(); 2]; ROWS];
            for (acc, &b) in acc.iter_mut().zip(bias) {
                *acc = [_mm512_set1_ps(b); 2];
            }
            let rows = planes.chunks_exact(plane_len).take(g.c_in).flat_map(|plane| {
                (0..kh).map(move |ky| plane.as_ptr().wrapping_add((2 * oy + ky) * row_len + ox0))
            });
            for (row, row_weights) in rows.zip(weights.chunks_exact(kw * ROWS)) {
                for (&start, w) in starts[..kw].iter().zip(row_weights.chunks_exact(ROWS)) {
                    let p = row.wrapping_add(start);
                    // Safety: inside `planes` with its slack (the caller's promise); lanes
                    // past `len` are never stored. Masked loads with every lane on: a plain
                    // `loadu` is a `copy_nonoverlapping` whose debug check (our build has
                    // them) ran in this loop, with a trip through the stack.
                    let (x0, x1) = unsafe {
                        (
                            _mm512_maskz_loadu_ps(ALL, p),
                            _mm512_maskz_loadu_ps(ALL, p.wrapping_add(16)),
                        )
                    };
                    for (acc, &w) in acc.iter_mut().zip(w) {
                        let b = _mm512_set1_ps(w);
                        acc[0] = _mm512_fmadd_ps(b, x0, acc[0]);
                        acc[1] = _mm512_fmadd_ps(b, x1, acc[1]);
                    }
                }
            }
            let dst = out.as_mut_ptr().wrapping_add(oy * ow + ox0);
            for (r, acc) in acc.iter().enumerate() {
                let row = dst.wrapping_add(r * oh * ow);
                // Safety: row `r` of the block at pixels `ox0..ox0 + len`.
                unsafe {
                    _mm512_mask_storeu_ps(row, masks[0], acc[0]);
                    _mm512_mask_storeu_ps(row.wrapping_add(16), masks[1], acc[1]);
                }
            }
        }
    }
}

// Safety: `convolve` writes every value of each image's output (every block's rows, tail
// blocks by mask).
super::image_convolution_op!(StemConv, "StemConv");

#[cfg(test)]
mod tests {
    use super::super::testing::{assert_close, uniform};
    use super::*;

    /// The convolution as its definition says, in plain loops over the unpadded input.
    fn reference(g: &Geometry, c_out: usize, input: &[f32], weights: &[f32], bias: &[f32]) -> Vec<f32> {
        let [oh, ow] = g.output().unwrap();
        let [kh, kw] = g.kernel;
        let mut out = vec![0f32; c_out * oh * ow];
        for co in 0..c_out {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut sum = f64::from(bias[co]);
                    for ci in 0..g.c_in {
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let (y, x) = (
                                    (2 * oy + ky) as isize - g.pads[0] as isize,
                                    (2 * ox + kx) as isize - g.pads[1] as isize,
                                );
                                if y < 0 || x < 0 || y >= g.h as isize || x >= g.w as isize {
                                    continue;
                                }
                                let v = input[(ci * g.h + y as usize) * g.w + x as usize];
                                sum += f64::from(weights[((co * g.c_in + ci) * kh + ky) * kw + kx])
                                    * f64::from(v);
                            }
                        }
                    }
                    out[(co * oh + oy) * ow + ox] = sum as f32;
                }
            }
        }
        out
    }

    /// ETH-XGaze's stem and the MediaPipe networks' (3 × 3, padded on one side), odd sizes, a
    /// tail block and a row of one block: within f32 rounding of the definition, on one thread
    /// and with the blocks in two halves on a pool of two.
    #[test]
    fn stem_convolutions_give_the_definitions_values() {
        use tract_linalg::multithread::multithread_tract_scope;
        if !available() {
            println!("StemConv not checked: this CPU has no AVX-512");
            return;
        }
        let two = Arc::new(rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap());
        let mut rng = crate::rng::SplitMix64::new(11);
        for (c_in, h, w, kernel, pads, c_out) in [
            (3, 30, 75, [7, 7], [3, 3, 3, 3], 16),
            (3, 17, 16, [3, 3], [0, 0, 1, 1], 8),
            (1, 9, 40, [5, 3], [2, 1, 2, 1], 24),
            (4, 5, 5, [3, 3], [1, 1, 1, 1], 8),
        ] {
            let g = Geometry {
                c_in,
                h,
                w,
                kernel,
                strides: [2, 2],
                pads,
            };
            let mut random = |k: usize| uniform(&mut rng, k);
            let (input, weights, bias) = (
                random(c_in * h * w),
                random(c_out * c_in * kernel[0] * kernel[1]),
                random(c_out),
            );
            let op = StemConv::new(g.clone(), &weights, &bias).unwrap();
            let expected = reference(&g, c_out, &input, &weights, &bias);
            let [oh, ow] = op.out;
            let mut alone = vec![f32::NAN; c_out * oh * ow];
            op.convolve(&input, &mut alone).unwrap();
            let mut split = vec![f32::NAN; c_out * oh * ow];
            multithread_tract_scope(Executor::MultiThread(two.clone()), || {
                op.convolve(&input, &mut split)
            })
            .unwrap();
            for (got, how) in [(&alone, "one thread"), (&split, "two")] {
                assert_close(got, &expected, 1e-4, &format!("{g:?} → {c_out} on {how}"));
            }
        }
    }

    #[test]
    fn shapes_that_disagree_are_refused() {
        let g = Geometry {
            c_in: 3,
            h: 8,
            w: 8,
            kernel: [3, 3],
            strides: [2, 2],
            pads: [1, 1, 1, 1],
        };
        assert!(StemConv::new(g.clone(), &[0.0; 8 * 27], &[0.0; 8]).is_some());
        assert!(
            StemConv::new(g.clone(), &[0.0; 8 * 26], &[0.0; 8]).is_none(),
            "weights"
        );
        assert!(
            StemConv::new(g.clone(), &[0.0; 6 * 27], &[0.0; 6]).is_none(),
            "a part block"
        );
        let no_output = Geometry {
            h: 1,
            pads: [0; 4],
            ..g
        };
        assert!(StemConv::new(no_output, &[0.0; 8 * 27], &[0.0; 8]).is_none());
    }
}
