//! The dynamic-int8 convolution as onnxruntime's `quantize_dynamic` writes it —
//! `DynamicQuantizeLinear` → `Pad` (with the zero point) → `ConvInteger` → `Cast` → `Mul`
//! (the two scales) → `Add` (bias) — as one op of ours ([`fuse`] finds the chains in the ONNX
//! graph). tract cannot load that `Pad` (its value is computed) and rten runs `ConvInteger` at
//! a tenth of what this CPU's AMX tiles do (docs/PERFORMANCE.md). The sums are the integer
//! sums `ConvInteger` defines, scaled as the graph scales them, so the values are the graph's.

mod fuse;
mod gemm;

pub(in crate::infer) use fuse::{fuse_dynamic_int8, register};

use super::simd_copies;
use super::ConvGeometry as Geometry;
use gemm::{Columns, Kernel, PackedWeights, BLOCK, CHUNK, GROUP};
use rayon::ThreadPool;
use std::sync::Mutex;
use tract_linalg::multithread::{current_tract_executor, Executor};
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::{args_1, as_op, op_as_typed_op, op_out_of_plan};

/// What the fused convolution reads of a convolution's shape (its pads hold the input's zero
/// point: zeros once shifted).
impl Geometry {
    fn patch_len(&self) -> usize {
        self.kernel[0] * self.kernel[1] * self.c_in
    }

    /// Stride 1 over whole chunks of channels: the activations read straight from the padded
    /// image's four-channel planes, a column per padded column (those past the output's width
    /// are computed and dropped).
    fn direct(&self) -> bool {
        self.strides == [1, 1] && self.c_in.is_multiple_of(CHUNK)
    }

    /// Pixels in one plane of four channels: the padded image, and slack for a direct product's
    /// last block, which reads up to `BLOCK + kw` pixels past it.
    fn plane_pixels(&self) -> usize {
        let [hp, wp] = self.padded();
        hp * wp + BLOCK + self.kernel[1]
    }

    /// Whole groups of four channels: the image is stored as planes of four (a gathered patch
    /// then takes a pixel's four bytes at once), else NCHW.
    fn in_planes(&self) -> bool {
        self.c_in.is_multiple_of(GROUP)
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
    /// One run's buffers, kept from run to run (a plan runs its nodes one at a time).
    scratch: Arc<Mutex<Scratch>>,
}

/// Where the product's columns (pixels) come from, fixed by the geometry.
#[derive(Debug, Clone)]
struct Layout {
    /// Columns per output row: the padded width (`direct`: the columns past the output's width
    /// are computed and dropped) or the output's width (gathered patches).
    columns: usize,
    count: usize,
    count_padded: usize,
    /// Bytes between two groups of four patch bytes of one pixel.
    group_stride: usize,
    /// Each chunk's offset.
    koffs: Vec<usize>,
    /// Each tap's pixel offset in the padded image from the output pixel's first input pixel.
    taps: Vec<usize>,
    /// Each output pixel's column and its first input pixel in the padded image.
    pixels: Vec<(usize, usize)>,
}

#[derive(Default)]
struct Scratch {
    /// Two halves, one for each side of the split fill.
    row_buffers: Vec<u8>,
    /// The quantised input, padded at the zero point: planes of four channels
    /// (`[c / 4][pixel][4]`, each plane with slack for a direct product's last block), or NCHW
    /// where the channels are not whole groups of four.
    image: Vec<u8>,
    /// Gathered patches, `[k / 4][pixel][4]`.
    patches: Vec<u8>,
    /// `[c_out][count_padded]`.
    sums: Vec<i32>,
    /// Σ raw input over each padded pixel's channels, in two halves (each half's channels).
    pixel_sums: Vec<i32>,
    column_terms: Vec<i32>,
}

impl std::fmt::Debug for QuantConv {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "QuantConv({:?} → {} channels, {:?})",
            self.geometry, self.weights.c_out, self.weights.kernel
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
        let kernel = kernel.for_channels(c_out);
        let packed = PackedWeights::new(c_out, k_len, kernel, raw);
        let taps: Vec<usize> = (0..kh * kw).map(|t| (t / kw) * wp + t % kw).collect();
        let direct = geometry.direct();
        let columns = if direct { wp } else { ow };
        let count = oh * columns;
        let count_padded = count.div_ceil(BLOCK) * BLOCK;
        let plane = geometry.plane_pixels();
        let (group_stride, koffs) = if direct {
            let per_tap = c / CHUNK;
            let koffs = (0..packed.chunks)
                .map(|kc| ((kc % per_tap) * (CHUNK / GROUP) * plane + taps[kc / per_tap]) * GROUP)
                .collect();
            (plane * GROUP, koffs)
        } else {
            let group_stride = count_padded * GROUP;
            (
                group_stride,
                (0..packed.chunks)
                    .map(|kc| kc * (CHUNK / GROUP) * group_stride)
                    .collect(),
            )
        };
        let [sy, sx] = geometry.strides;
        let pixels = (0..oh)
            .flat_map(|oy| (0..ow).map(move |ox| (oy * columns + ox, oy * sy * wp + ox * sx)))
            .collect();
        let scratch = Scratch {
            row_buffers: vec![0; 2 * GROUP * geometry.w],
            image: if geometry.in_planes() {
                vec![0; c * plane]
            } else {
                vec![0; c * hp * wp]
            },
            patches: if direct {
                Vec::new()
            } else {
                vec![0; packed.chunks * CHUNK * count_padded]
            },
            sums: vec![0; count_padded * c_out],
            pixel_sums: vec![0; 2 * hp * wp],
            column_terms: vec![0; count],
        };
        Some(Self {
            out: [oh, ow],
            layout: Layout {
                columns,
                count,
                count_padded,
                group_stride,
                koffs,
                taps,
                pixels,
            },
            weights: Arc::new(packed),
            weight_sums: Arc::new(weight_sums),
            weight_zero: i32::from(weight_zero),
            weight_scale,
            bias: Arc::new(bias.to_vec()),
            scratch: Arc::new(Mutex::new(scratch)),
            geometry,
        })
    }

    /// The input `[c_in, h, w]` and output `[c_out, oh, ow]` of one image.
    fn image_dims(&self) -> ([usize; 3], [usize; 3]) {
        let (g, [oh, ow]) = (&self.geometry, self.out);
        ([g.c_in, g.h, g.w], [self.weights.c_out, oh, ow])
    }

    /// The convolution of one `[c_in, h, w]` image into `[c_out, out_h, out_w]`.
    fn convolve(&self, input: &[f32], output: &mut [f32]) -> TractResult<()> {
        convolve_simd(self, input, output)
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
            row_buffers,
            image,
            patches,
            sums,
            pixel_sums,
            column_terms,
        } = &mut *scratch;
        let pool = match current_tract_executor() {
            Executor::MultiThread(pool) if pool.current_num_threads() > 1 => Some(pool),
            _ => None,
        };
        let pool = pool.as_deref();
        let (scale, zero) = quantisation(input);
        // The activations, and Σ raw input over each input pixel's channels (for the zero
        // points), each half of the channels on its own side.
        let half_sums = pixel_sums.len() / 2;
        let (sums_a, sums_b) = pixel_sums.split_at_mut(half_sums);
        if g.in_planes() {
            let groups = g.c_in / GROUP;
            let (half, plane) = (groups / 2, image.len() / groups);
            let (image_a, image_b) = image.split_at_mut(half * plane);
            let (rows_a, rows_b) = row_buffers.split_at_mut(GROUP * g.w);
            let quantised = Quantised { input, scale, zero };
            side_by_side(
                pool,
                || fill_planes(g, &quantised, 0, image_a, rows_a, sums_a),
                || fill_planes(g, &quantised, half, image_b, rows_b, sums_b),
            );
        } else {
            fill_nchw(g, input, scale, zero, image, sums_a);
            sums_b.fill(0);
        }
        for (a, &b) in sums_a.iter_mut().zip(&*sums_b) {
            *a = a.wrapping_add(b);
        }
        let pixel_sums = &*sums_a;
        for &(q, first) in &l.pixels {
            column_terms[q] = l
                .taps
                .iter()
                .fold(0i32, |s, &t| s.wrapping_add(pixel_sums[first + t]));
        }
        let base = if g.direct() {
            &image[..]
        } else {
            self.gather(pool, image, patches);
            &patches[..]
        };
        let columns = Columns {
            base,
            group_stride: l.group_stride,
            koffs: &l.koffs,
        };
        // Σ(x − xz)(w − wz) = Σx(w − c) + (c − wz)Σx − xz Σw + k xz wz, c the packing's centre.
        let (xz, wz) = (i32::from(zero), self.weight_zero);
        let centre = self.weights.centre;
        let k_term = (g.patch_len() as i32).wrapping_mul(xz).wrapping_mul(wz);
        for &(q, _) in &l.pixels {
            column_terms[q] = column_terms[q].wrapping_mul(centre - wz).wrapping_add(k_term);
        }
        let scaling = Scaling {
            column_terms,
            out_scale: scale * self.weight_scale,
            xz,
        };
        self.multiply_out(pool, &columns, sums, &scaling, output)
    }

    /// Each output pixel's patch into `patches` (`[k / 4][pixel][4]`), from the image's planes
    /// four bytes at a time, in two halves of the patch side by side on `pool`; from an NCHW
    /// image byte by byte.
    fn gather(&self, pool: Option<&ThreadPool>, image: &[u8], patches: &mut [u8]) {
        let (g, l) = (&self.geometry, &self.layout);
        if !g.in_planes() {
            let (c, plane) = (g.c_in, image.len() / g.c_in);
            for (t, &tap) in l.taps.iter().enumerate() {
                for (ch, source) in image.chunks_exact(plane).enumerate() {
                    let k = t * c + ch;
                    let group = &mut patches[(k / GROUP) * l.group_stride..][..l.count * GROUP];
                    for (x, &(_, first)) in group.chunks_exact_mut(GROUP).zip(&l.pixels) {
                        x[k % GROUP] = source[first + tap];
                    }
                }
            }
            return;
        }
        let per_tap = g.c_in / GROUP;
        let groups = l.taps.len() * per_tap;
        let half = groups / 2;
        let (a, b) = patches.split_at_mut(half * l.group_stride);
        side_by_side(
            pool,
            || gather_groups(l, image, per_tap, 0..half, a),
            || gather_groups(l, image, per_tap, half..groups, b),
        );
    }

    /// The integer product into `sums` and from it `output`, its output channels in two halves
    /// side by side where tract runs on a pool of two or more (the gaze network's, when the
    /// start-up probe found that it pays) — except AMX's product: there two halves ran 13.3 →
    /// 18.0 ms (the two vCPUs shared one core's tile unit; docs/PERFORMANCE.md).
    fn multiply_out(
        &self,
        pool: Option<&ThreadPool>,
        columns: &Columns,
        sums: &mut [i32],
        scaling: &Scaling,
        output: &mut [f32],
    ) -> TractResult<()> {
        let w = &*self.weights;
        let count = self.layout.count_padded;
        let plane = self.out[0] * self.out[1];
        let part = |channels: std::ops::Range<usize>, sums: &mut [i32], output: &mut [f32]| {
            let first = channels.start;
            gemm::multiply(columns, w, channels, count, sums)?;
            scale_out(self, scaling, first, sums, output);
            Ok::<(), String>(())
        };
        let result = match pool {
            Some(pool) if w.kernel != Kernel::Amx => {
                let rows = w.kernel.rows();
                let half = (w.c_out / rows).div_ceil(2) * rows;
                let (sums_a, sums_b) = sums.split_at_mut(half * count);
                let (out_a, out_b) = output.split_at_mut(half * plane);
                let (a, b) = side_by_side(
                    Some(pool),
                    || part(0..half, sums_a, out_a),
                    || part(half..w.c_out, sums_b, out_b),
                );
                a.and(b)
            }
            _ => part(0..w.c_out, sums, output),
        };
        result.map_err(|e| format_err!("QuantConv: {e}"))
    }

    /// Channels `first..` of the sums (`[channel][count_padded]`) with the zero points' terms,
    /// scaled and biased, into their output planes: a channel's row of sums to its output row,
    /// contiguous both (vectorised).
    #[inline(always)]
    fn scale_out(&self, s: &Scaling, first: usize, sums: &[i32], output: &mut [f32]) {
        let [oh, ow] = self.out;
        let l = &self.layout;
        let channels = output
            .chunks_exact_mut(oh * ow)
            .zip(sums.chunks_exact(l.count_padded))
            .enumerate();
        for (i, (plane, sums)) in channels {
            let co = first + i;
            let (channel_term, bias) = (s.xz.wrapping_mul(self.weight_sums[co]), self.bias[co]);
            for (oy, out_row) in plane.chunks_exact_mut(ow).enumerate() {
                let q0 = oy * l.columns;
                let row = sums[q0..q0 + ow].iter().zip(&s.column_terms[q0..q0 + ow]);
                for (out, (&sum, &term)) in out_row.iter_mut().zip(row) {
                    let acc = sum.wrapping_add(term).wrapping_sub(channel_term);
                    *out = acc as f32 * s.out_scale + bias;
                }
            }
        }
    }
}

/// `a` and `b` side by side on `pool`, else one after the other.
fn side_by_side<RA: Send, RB: Send>(
    pool: Option<&ThreadPool>,
    a: impl FnOnce() -> RA + Send,
    b: impl FnOnce() -> RB + Send,
) -> (RA, RB) {
    match pool {
        Some(pool) => pool.install(|| rayon::join(a, b)),
        None => (a(), b()),
    }
}

simd_copies!(
    /// [`QuantConv::convolve_here`] for this CPU's SIMD.
    fn convolve_simd(q: &QuantConv, input: &[f32], output: &mut [f32]) -> TractResult<()> = QuantConv::convolve_here;
);
simd_copies!(
    /// [`QuantConv::scale_out`] for this CPU's SIMD (it runs in a closure of its own).
    fn scale_out(q: &QuantConv, s: &Scaling, first: usize, sums: &[i32], output: &mut [f32]) = QuantConv::scale_out;
);
simd_copies!(
    /// [`fill_planes_here`] for this CPU's SIMD (it runs in a closure of its own).
    fn fill_planes(
        g: &Geometry,
        x: &Quantised,
        first_group: usize,
        image: &mut [u8],
        row_buffers: &mut [u8],
        pixel_sums: &mut [i32],
    ) = fill_planes_here;
);
simd_copies!(
    /// [`gather_groups_here`] for this CPU's SIMD (it runs in a closure of its own).
    fn gather_groups(l: &Layout, image: &[u8], per_tap: usize, groups: std::ops::Range<usize>, part: &mut [u8]) = gather_groups_here;
);

/// The patch groups `groups` into `part` (`[group][pixel][4]`, a group every
/// `l.group_stride` bytes), each pixel's four bytes from the image's planes of four channels
/// (`per_tap` planes, one a channel group).
#[inline(always)]
fn gather_groups_here(
    l: &Layout,
    image: &[u8],
    per_tap: usize,
    groups: std::ops::Range<usize>,
    part: &mut [u8],
) {
    let plane = image.len() / per_tap;
    for (kg, group) in groups.zip(part.chunks_exact_mut(l.group_stride)) {
        let (tap, source) = (l.taps[kg / per_tap], &image[(kg % per_tap) * plane..][..plane]);
        for (x, &(_, first)) in group[..l.count * GROUP].chunks_exact_mut(GROUP).zip(&l.pixels) {
            x.copy_from_slice(&source[(first + tap) * GROUP..][..GROUP]);
        }
    }
}

/// What [`QuantConv::scale_out`] reads besides the sums.
struct Scaling<'a> {
    /// Per pixel: the terms of the zero points that do not depend on the output channel.
    column_terms: &'a [i32],
    out_scale: f32,
    xz: i32,
}

/// `DynamicQuantizeLinear`'s scale and zero point for `xs`, as the ONNX operator defines them
/// (the range always holds 0).
#[inline(always)]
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

/// 1.5 · 2²³: adding and taking it away rounds an `f32` below 2²² to the nearest integer, ties
/// to even, as `DynamicQuantizeLinear` rounds.
const MAGIC: f32 = 12_582_912.0;

/// `x` on the `u8` grid of `scale` and `zero` (`QuantizeLinear`: x / scale rounded half to
/// even, plus the zero point, saturated), without a branch so that it vectorises.
#[inline(always)]
fn quantise(x: f32, scale: f32, zero: u8) -> u8 {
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

/// An NCHW `f32` input and the `u8` grid it is quantised to.
struct Quantised<'a> {
    input: &'a [f32],
    scale: f32,
    zero: u8,
}

/// The input's channel groups from `first_group` on, as many as `image` holds, quantised into
/// planes of four channels (`[group][pixel][4]`, padded; pads and slack at the zero point),
/// and their Σ over each padded pixel into `pixel_sums`. Four channel rows are quantised whole
/// (vectorised), then interleaved.
#[inline(always)]
fn fill_planes_here(
    g: &Geometry,
    x: &Quantised,
    first_group: usize,
    image: &mut [u8],
    row_buffers: &mut [u8],
    pixel_sums: &mut [i32],
) {
    let [_, wp] = g.padded();
    image.fill(x.zero);
    pixel_sums.fill(0);
    let plane = g.plane_pixels() * GROUP;
    let in_plane = g.h * g.w;
    for (group, planes) in (first_group..).zip(image.chunks_exact_mut(plane)) {
        for y in 0..g.h {
            let channel_row = |b: usize| &x.input[(group * GROUP + b) * in_plane + y * g.w..][..g.w];
            let row = &mut planes[((y + g.pads[0]) * wp + g.pads[1]) * GROUP..][..g.w * GROUP];
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx512f") {
                // Safety: the CPU has AVX-512 F; each channel row holds the pixels `row` takes.
                unsafe { quantise_four_avx512([0, 1, 2, 3].map(channel_row), x.scale, x.zero, row) };
                continue;
            }
            for (b, buffer) in row_buffers.chunks_exact_mut(g.w).enumerate() {
                for (q, &v) in buffer.iter_mut().zip(channel_row(b)) {
                    *q = quantise(v, x.scale, x.zero);
                }
            }
            for (x, pixel) in row.chunks_exact_mut(GROUP).enumerate() {
                for (b, v) in pixel.iter_mut().enumerate() {
                    *v = row_buffers[b * g.w + x];
                }
            }
        }
        add_plane(pixel_sums, planes, GROUP);
    }
}

/// Four channel rows quantised as [`quantise`] does each value, interleaved into `out`
/// (`[pixel][4]`, `out.len() / 4` pixels), sixteen pixels a step (the last step masked): in
/// one pass, where the portable path quantises into row buffers and interleaves byte by byte.
///
/// # Safety
/// The CPU must have AVX-512 F; each row must hold at least `out.len() / 4` values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn quantise_four_avx512(rows: [&[f32]; GROUP], scale: f32, zero: u8, out: &mut [u8]) {
    use std::arch::x86_64::*;
    const LANES: usize = 16;
    let pixels = out.len() / GROUP;
    let [scale, zero] = [scale, f32::from(zero)].map(|v| _mm512_set1_ps(v));
    let [low, high, magic, none, top] = [-512.0, 512.0, MAGIC, 0.0, 255.0].map(|v| _mm512_set1_ps(v));
    for x0 in (0..pixels).step_by(LANES) {
        let mask = (u32::MAX >> (32 - (pixels - x0).min(LANES))) as __mmask16;
        let mut word = _mm512_setzero_si512();
        for (c, row) in rows.iter().enumerate() {
            // Safety: the masked lanes are neither read nor written; the rest lie inside the
            // rows and `out` (the caller's promise).
            let v = unsafe { _mm512_maskz_loadu_ps(mask, row.as_ptr().add(x0)) };
            let v = _mm512_div_ps(v, scale);
            // `max` returns its second operand where the first is a NaN: -512, as the selects.
            let v = _mm512_min_ps(_mm512_max_ps(v, low), high);
            let v = _mm512_add_ps(_mm512_sub_ps(_mm512_add_ps(v, magic), magic), zero);
            let v = _mm512_min_ps(_mm512_max_ps(v, none), top);
            let byte = _mm512_sllv_epi32(_mm512_cvttps_epi32(v), _mm512_set1_epi32(8 * c as i32));
            word = _mm512_or_si512(word, byte);
        }
        // Safety: as above.
        unsafe { _mm512_mask_storeu_epi32(out.as_mut_ptr().add(x0 * GROUP).cast(), mask, word) };
    }
}

/// Adds each pixel's `step` values in `values` to its sum.
#[inline(always)]
fn add_plane(sums: &mut [i32], values: &[u8], step: usize) {
    for (sum, pixel) in sums.iter_mut().zip(values.chunks_exact(step)) {
        *sum = sum.wrapping_add(pixel.iter().fold(0i32, |s, &v| s.wrapping_add(i32::from(v))));
    }
}

/// `input` quantised into a padded NCHW `image`, pads at the zero point, and Σ over each padded
/// pixel's channels into `pixel_sums`.
#[inline(always)]
fn fill_nchw(g: &Geometry, input: &[f32], scale: f32, zero: u8, image: &mut [u8], pixel_sums: &mut [i32]) {
    let [hp, wp] = g.padded();
    image.fill(zero);
    pixel_sums.fill(0);
    for (values, plane) in input.chunks_exact(g.h * g.w).zip(image.chunks_exact_mut(hp * wp)) {
        for (y, row) in values.chunks_exact(g.w).enumerate() {
            let dst = &mut plane[(y + g.pads[0]) * wp + g.pads[1]..][..g.w];
            for (q, &x) in dst.iter_mut().zip(row) {
                *q = quantise(x, scale, zero);
            }
        }
        add_plane(pixel_sums, plane, 1);
    }
}

// Safety: `convolve` writes every value of each image's output (every channel, row and
// column).
super::image_convolution_op!(QuantConv, "QuantConv");

#[cfg(test)]
mod tests;
