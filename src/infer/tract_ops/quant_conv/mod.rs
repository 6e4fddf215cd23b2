//! The dynamic-int8 convolution as onnxruntime's `quantize_dynamic` writes it —
//! `DynamicQuantizeLinear` → `Pad` (with the zero point) → `ConvInteger` → `Cast` → `Mul`
//! (the two scales) → `Add` (bias) — as one op of ours ([`fuse`] finds the chains in the ONNX
//! graph). tract cannot load that `Pad` (its value is computed) and rten runs `ConvInteger` at
//! a tenth of what this CPU's AMX tiles do (docs/PERFORMANCE.md). The sums are the integer
//! sums `ConvInteger` defines, scaled as the graph scales them, so the values are the graph's.

mod fuse;
mod gemm;

pub(in crate::infer) use fuse::{fuse_dynamic_int8, register};

use gemm::{Kernel, PackedWeights, Rows, BLOCK, CHUNK};
use std::sync::Mutex;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::{args_1, as_op, op_as_typed_op, op_out_of_plan};

/// A convolution's shape: input `[1, c_in, h, w]`, kernel `kh × kw`, strides, pads
/// `[top, left, bottom, right]` (filled with the input's zero point, i.e. zeros).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub(super) struct Geometry {
    pub c_in: usize,
    pub h: usize,
    pub w: usize,
    pub kernel: [usize; 2],
    pub strides: [usize; 2],
    pub pads: [usize; 4],
}

impl Geometry {
    fn padded(&self) -> [usize; 2] {
        [
            self.h + self.pads[0] + self.pads[2],
            self.w + self.pads[1] + self.pads[3],
        ]
    }

    pub fn output(&self) -> Option<[usize; 2]> {
        let [hp, wp] = self.padded();
        let [kh, kw] = self.kernel;
        let [sy, sx] = self.strides;
        (hp >= kh && wp >= kw && sy > 0 && sx > 0).then(|| [(hp - kh) / sy + 1, (wp - kw) / sx + 1])
    }

    fn patch_len(&self) -> usize {
        self.kernel[0] * self.kernel[1] * self.c_in
    }

    /// Stride 1 over whole chunks of channels: rows read straight from the padded image, one per
    /// padded column (those past the output's width are computed and dropped).
    fn direct(&self) -> bool {
        self.strides == [1, 1] && self.c_in.is_multiple_of(CHUNK)
    }
}

/// The fused op, weights packed and buffers sized at load.
#[derive(Clone)]
pub(super) struct QuantConv {
    geometry: Geometry,
    out: [usize; 2],
    layout: Layout,
    weights: Arc<PackedWeights>,
    /// Σ raw weights per output channel.
    weight_sums: Arc<Vec<i32>>,
    weight_zero: i32,
    weight_scale: f32,
    bias: Arc<Vec<f32>>,
    kernel: Kernel,
    /// One run's buffers, kept from run to run (a plan runs its nodes one at a time).
    scratch: Arc<Mutex<Scratch>>,
}

/// Where the product's rows come from, fixed by the geometry.
#[derive(Debug, Clone)]
struct Layout {
    /// Rows: one per padded column (`direct`) or per output pixel (gathered patches).
    columns: usize,
    rows: usize,
    rows_padded: usize,
    /// Each chunk's offset in a row.
    koffs: Vec<usize>,
    /// Each tap's pixel offset in the padded image from the row's first pixel.
    taps: Vec<usize>,
}

#[derive(Default)]
struct Scratch {
    row_buffer: Vec<u8>,
    image: Vec<u8>,
    patches: Vec<u8>,
    sums: Vec<i32>,
    pixel_sums: Vec<i32>,
    row_terms: Vec<i32>,
}

impl std::fmt::Debug for QuantConv {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "QuantConv({:?} → {} channels, {:?})",
            self.geometry, self.weights.c_out, self.kernel
        )
    }
}

impl PartialEq for QuantConv {
    fn eq(&self, other: &Self) -> bool {
        self.geometry == other.geometry && Arc::ptr_eq(&self.weights, &other.weights)
    }
}
impl Eq for QuantConv {}

impl QuantConv {
    /// `weights` `[c_out, c_in, kh, kw]` raw `u8` with one zero point and one scale, `bias` one
    /// per output channel. `None` when the shapes disagree or the sums could overflow `i32`.
    pub fn new(
        geometry: Geometry,
        weights: &[u8],
        weight_zero: u8,
        weight_scale: f32,
        bias: &[f32],
        kernel: Kernel,
    ) -> Option<Self> {
        let [oh, ow] = geometry.output()?;
        let [hp, wp] = geometry.padded();
        let [kh, kw] = geometry.kernel;
        let k_len = geometry.patch_len();
        let c_out = bias.len();
        let c = geometry.c_in;
        // |Σ| ≤ 4 · k · 255² must stay inside i32 (see `convolve`).
        let fits = k_len > 0 && c_out > 0 && k_len < (i32::MAX as usize) / (4 * 255 * 255);
        if !fits || weights.len() != c_out * k_len || !weight_scale.is_finite() {
            return None;
        }
        // Patch byte k = (ky · kw + kx) · c_in + c: channels last, as the image is laid out.
        let raw = |co: usize, k: usize| {
            let (tap, ch) = (k / c, k % c);
            weights[((co * c + ch) * kh + tap / kw) * kw + tap % kw]
        };
        let weight_sums = (0..c_out)
            .map(|co| (0..k_len).map(|k| i32::from(raw(co, k))).sum())
            .collect();
        let packed = PackedWeights::new(c_out, k_len, raw);
        let taps: Vec<usize> = (0..kh * kw).map(|t| (t / kw) * wp + t % kw).collect();
        let (columns, koffs) = if geometry.direct() {
            (
                wp,
                (0..packed.chunks)
                    .map(|kc| taps[kc * CHUNK / c] * c + kc * CHUNK % c)
                    .collect(),
            )
        } else {
            (ow, (0..packed.chunks).map(|kc| kc * CHUNK).collect())
        };
        let rows = oh * columns;
        let rows_padded = rows.div_ceil(BLOCK) * BLOCK;
        let k_pad = packed.chunks * CHUNK;
        // The direct rows of the last block read past the image: slack, at the zero point too.
        let slack = (BLOCK + kh * wp + kw) * c;
        let scratch = Scratch {
            row_buffer: vec![0; geometry.w],
            image: vec![0; hp * wp * c + slack],
            patches: if geometry.direct() {
                Vec::new()
            } else {
                vec![0; rows_padded * k_pad]
            },
            sums: vec![0; rows_padded * c_out],
            pixel_sums: vec![0; hp * wp],
            row_terms: vec![0; rows],
        };
        let kernel = if kernel == Kernel::Amx && !c_out.is_multiple_of(BLOCK) {
            Kernel::Portable
        } else {
            kernel
        };
        Some(Self {
            out: [oh, ow],
            layout: Layout {
                columns,
                rows,
                rows_padded,
                koffs,
                taps,
            },
            weights: Arc::new(packed),
            weight_sums: Arc::new(weight_sums),
            weight_zero: i32::from(weight_zero),
            weight_scale,
            bias: Arc::new(bias.to_vec()),
            kernel,
            scratch: Arc::new(Mutex::new(scratch)),
            geometry,
        })
    }

    /// The convolution of one `[c_in, h, w]` image into `[c_out, out_h, out_w]`.
    fn convolve(&self, input: &[f32], output: &mut [f32]) -> TractResult<()> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512bw") {
            // Safety: the CPU has the features the copy is compiled for.
            return unsafe { self.convolve_avx512(input, output) };
        }
        self.convolve_here(input, output)
    }

    /// [`Self::convolve_here`] compiled for AVX-512: the loops around the product vectorise
    /// 16 wide instead of baseline x86-64's 4 (the sums and roundings are the same).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx2")]
    unsafe fn convolve_avx512(&self, input: &[f32], output: &mut [f32]) -> TractResult<()> {
        self.convolve_here(input, output)
    }

    #[inline(always)]
    fn convolve_here(&self, input: &[f32], output: &mut [f32]) -> TractResult<()> {
        let g = &self.geometry;
        let l = &self.layout;
        let mut scratch = self
            .scratch
            .lock()
            .map_err(|_| format_err!("QuantConv scratch poisoned"))?;
        let Scratch {
            row_buffer,
            image,
            patches,
            sums,
            pixel_sums,
            row_terms,
        } = &mut *scratch;
        let (scale, zero) = quantisation(input);
        fill_padded(g, input, scale, zero, row_buffer, image);
        let [_, wp] = g.padded();
        let [sy, sx] = g.strides;
        let c = g.c_in;
        let first_pixel = |q: usize| (q / l.columns) * sy * wp + (q % l.columns) * sx;
        let rows = if g.direct() {
            Rows {
                base: image,
                row_stride: c,
                koffs: &l.koffs,
            }
        } else {
            let k_pad = self.weights.chunks * CHUNK;
            for (q, patch) in patches.chunks_exact_mut(k_pad).take(l.rows).enumerate() {
                let first = first_pixel(q);
                for (t, &tap) in l.taps.iter().enumerate() {
                    let pixel = first + tap;
                    patch[t * c..(t + 1) * c].copy_from_slice(&image[pixel * c..(pixel + 1) * c]);
                }
            }
            Rows {
                base: patches,
                row_stride: k_pad,
                koffs: &l.koffs,
            }
        };
        // One thread: two halves side by side on tract's pool ran 13.3 → 18.0 ms here (the
        // two vCPUs may share one core's AMX unit; docs/PERFORMANCE.md).
        gemm::multiply(self.kernel, &rows, &self.weights, l.rows_padded, sums)
            .map_err(|e| format_err!("QuantConv: {e}"))?;
        // The zero points' terms: Σ(x − xz)(w − wz) = Σx(w − 128) + (128 − wz)Σx − xz Σw + k xz wz.
        for (sum, pixel) in pixel_sums.iter_mut().zip(image.chunks_exact(c)) {
            *sum = pixel.iter().fold(0i32, |s, &v| s.wrapping_add(i32::from(v)));
        }
        let (xz, wz) = (i32::from(zero), self.weight_zero);
        let k_term = g.patch_len() as i32 * xz * wz;
        let [oh, ow] = self.out;
        for q in (0..oh).flat_map(|oy| (0..ow).map(move |ox| oy * l.columns + ox)) {
            let first = first_pixel(q);
            let patch_sum: i32 = l.taps.iter().map(|&t| pixel_sums[first + t]).sum();
            row_terms[q] = (128 - wz) * patch_sum + k_term;
        }
        let scaling = Scaling {
            sums,
            row_terms,
            out_scale: scale * self.weight_scale,
            xz,
        };
        self.scale_out(&scaling, output);
        Ok(())
    }

    /// The sums with the zero points' terms, scaled and biased, into `output`. Tiles of 16 pixels × 16 channels: the sums are read a
    /// pixel's channels at a time (contiguous, vectorised), then written a channel's pixels at a
    /// time (NCHW).
    #[inline(always)]
    fn scale_out(&self, s: &Scaling, output: &mut [f32]) {
        const T: usize = 16;
        let [oh, ow] = self.out;
        let plane = oh * ow;
        let c_out = self.weights.c_out;
        let columns = self.layout.columns;
        for co0 in (0..c_out).step_by(T) {
            let n = T.min(c_out - co0);
            let channel_terms: [i32; T] = std::array::from_fn(|j| {
                if j < n {
                    s.xz.wrapping_mul(self.weight_sums[co0 + j])
                } else {
                    0
                }
            });
            let biases: [f32; T] = std::array::from_fn(|j| if j < n { self.bias[co0 + j] } else { 0.0 });
            for oy in 0..oh {
                for ox0 in (0..ow).step_by(T) {
                    let m = T.min(ow - ox0);
                    let mut tile = [[0f32; T]; T];
                    for (i, scaled) in tile.iter_mut().enumerate().take(m) {
                        let q = oy * columns + ox0 + i;
                        let mut row = [0i32; T];
                        row[..n].copy_from_slice(&s.sums[q * c_out + co0..q * c_out + co0 + n]);
                        let row_term = s.row_terms[q];
                        for j in 0..T {
                            let acc = row[j].wrapping_add(row_term).wrapping_sub(channel_terms[j]);
                            scaled[j] = acc as f32 * s.out_scale + biases[j];
                        }
                    }
                    for j in 0..n {
                        let start = (co0 + j) * plane + oy * ow + ox0;
                        for (out, scaled) in output[start..start + m].iter_mut().zip(&tile) {
                            *out = scaled[j];
                        }
                    }
                }
            }
        }
    }
}

/// What [`QuantConv::scale_out`] reads.
struct Scaling<'a> {
    sums: &'a [i32],
    row_terms: &'a [i32],
    out_scale: f32,
    xz: i32,
}

/// `DynamicQuantizeLinear`'s scale and zero point for `xs`, as the ONNX operator defines them
/// (the range always holds 0).
fn quantisation(xs: &[f32]) -> (f32, u8) {
    // Sixteen lanes so the fold vectorises; a NaN never wins a comparison.
    const LANES: usize = 16;
    let (mut lo, mut hi) = ([0f32; LANES], [0f32; LANES]);
    let mut chunks = xs.chunks_exact(LANES);
    for chunk in &mut chunks {
        for ((l, h), &x) in lo.iter_mut().zip(&mut hi).zip(chunk) {
            *l = if x < *l { x } else { *l };
            *h = if x > *h { x } else { *h };
        }
    }
    let rest = chunks.remainder();
    let lo = lo
        .iter()
        .chain(rest)
        .fold(0f32, |m, &x| if x < m { x } else { m });
    let hi = hi
        .iter()
        .chain(rest)
        .fold(0f32, |m, &x| if x > m { x } else { m });
    let scale = (hi - lo) / 255.0;
    let zero = round_even((0.0 - lo / scale).clamp(0.0, 255.0));
    (scale, zero as u8)
}

/// `x` rounded half to even, for |x| < 2²²: adding and taking away 1.5 · 2²³ leaves the
/// rounding to the FPU's default mode (`f32::round_ties_even` is a libm call on baseline x86-64).
fn round_even(x: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0;
    if x.abs() < 4_194_304.0 {
        (x + MAGIC) - MAGIC
    } else {
        x
    }
}

/// `x` on the `u8` grid of `scale` and `zero` (`QuantizeLinear`: x / scale rounded half to
/// even, plus the zero point, saturated), without a branch so that it vectorises.
#[inline(always)]
fn quantise(x: f32, scale: f32, zero: u8) -> u8 {
    const MAGIC: f32 = 12_582_912.0;
    // Selects, not `f32::max` (whose NaN rule keeps it scalar). Far past the grid either way is
    // the same saturated value; a NaN fails every comparison and becomes -512.
    let v = x / scale;
    let v = if v > -512.0 { v } else { -512.0 };
    let v = if v < 512.0 { v } else { 512.0 };
    let v = ((v + MAGIC) - MAGIC) + f32::from(zero);
    let v = if v > 0.0 { v } else { 0.0 };
    let v = if v < 255.0 { v } else { 255.0 };
    // Safety: `v` is finite and in [0, 255] (the selects above); `as` would add the saturating
    // cast's checks, which keep the loop scalar.
    unsafe { v.to_int_unchecked::<u8>() }
}

/// `input` (NCHW `f32`) quantised into the padded channels-last `image`; pads and slack at
/// the zero point. Each input row is quantised whole into `row_buffer` (it vectorises), then
/// spread over the pixels.
#[inline(always)]
fn fill_padded(g: &Geometry, input: &[f32], scale: f32, zero: u8, row_buffer: &mut [u8], image: &mut [u8]) {
    let [_, wp] = g.padded();
    let c = g.c_in;
    image.fill(zero);
    let plane = g.h * g.w;
    let row_buffer = &mut row_buffer[..g.w];
    for y in 0..g.h {
        let row = &mut image[((y + g.pads[0]) * wp + g.pads[1]) * c..][..g.w * c];
        for ch in 0..c {
            let values = &input[ch * plane + y * g.w..][..g.w];
            for (q, &x) in row_buffer.iter_mut().zip(values) {
                *q = quantise(x, scale, zero);
            }
            for (pixel, &q) in row.chunks_exact_mut(c).zip(row_buffer.iter()) {
                pixel[ch] = q;
            }
        }
    }
}

impl Op for QuantConv {
    fn name(&self) -> StaticName {
        "QuantConv".into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        Ok(vec![format!("{self:?}")])
    }

    op_as_typed_op!();
}

impl EvalOp for QuantConv {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let input = args_1!(inputs);
        let shape = input.shape();
        let g = &self.geometry;
        ensure!(
            shape.len() == 4 && shape[1..] == [g.c_in, g.h, g.w],
            "QuantConv on {shape:?}, built for {g:?}"
        );
        let batch = shape[0];
        let [oh, ow] = self.out;
        let c_out = self.weights.c_out;
        // Safety: `convolve` writes every value of each image's output (every channel, row and
        // column), and an error drops the tensor unread.
        let mut output = unsafe { Tensor::uninitialized::<f32>(&[batch, c_out, oh, ow])? };
        let data = input.try_as_plain_ram()?;
        let data = data.as_slice::<f32>()?;
        let mut out = output.try_as_plain_ram_mut()?;
        let out = out.as_slice_mut::<f32>()?;
        for (image, result) in data
            .chunks_exact(g.c_in * g.h * g.w)
            .zip(out.chunks_exact_mut(c_out * oh * ow))
        {
            self.convolve(image, result)?;
        }
        Ok(tvec!(output.into_tvalue()))
    }
}

impl TypedOp for QuantConv {
    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let batch = inputs[0].shape[0].clone();
        let [oh, ow] = self.out;
        Ok(tvec!(f32::fact(&[
            batch,
            self.weights.c_out.into(),
            oh.into(),
            ow.into()
        ])))
    }

    as_op!();
}

#[cfg(test)]
mod tests;
