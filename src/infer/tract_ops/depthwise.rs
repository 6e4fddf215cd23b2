//! 3 × 3 depthwise f32 convolutions (one filter per channel, stride 1 or 2), the MediaPipe
//! networks' twenty-odd a run: tract's `DepthWise` ran the face mesh's 5.7 M multiply-adds at
//! ~2.5 G/s on the AVX2 host (2.3 of its 6.3 ms; docs/PERFORMANCE.md). Here each output row is
//! the bias plus nine rows of the padded plane scaled by the taps, summed in a fixed order
//! (AVX2 + FMA eight outputs a register where the CPU has them, else slice loops that
//! vectorise); at stride 2 the padded rows are first split into their even and odd columns, so
//! the taps read contiguous values there too.

use std::sync::Mutex;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::{args_1, as_op, op_as_typed_op, op_out_of_plan};

/// Replaces by [`Depthwise3x3`] every convolution it covers. Returns how many.
pub(super) fn swap_depthwise(model: &mut TypedModel) -> TractResult<usize> {
    super::swap_each(model, depthwise)
}

/// The [`Depthwise3x3`] that computes what `node` does, when there is one: an f32 convolution
/// over a `[n, c, h, w]` image with one group per channel, constant `[c, 1, 3, 3]` weights and
/// bias, no dilation, stride 1 or 2.
fn depthwise(model: &TypedModel, node: &TypedNode) -> TractResult<Option<Depthwise3x3>> {
    let Some(conv) = super::const_conv(model, node)? else {
        return Ok(None);
    };
    let [c, h, w] = conv.image;
    let [sy, sx] = conv.strides;
    if conv.group != c || conv.c_out != c || conv.kernel != [3, 3] || sy != sx {
        return Ok(None);
    }
    let geometry = Geometry {
        c,
        h,
        w,
        stride: sy,
        pads: conv.pads,
    };
    Ok(Depthwise3x3::new(geometry, &conv.weights, &conv.bias))
}

/// A depthwise convolution's shape: input `[c, h, w]`, the same stride both ways, pads `[top,
/// left, bottom, right]` (zeros).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct Geometry {
    c: usize,
    h: usize,
    w: usize,
    stride: usize,
    pads: [usize; 4],
}

impl Geometry {
    fn padded(&self) -> [usize; 2] {
        [
            self.h + self.pads[0] + self.pads[2],
            self.w + self.pads[1] + self.pads[3],
        ]
    }

    fn output(&self) -> Option<[usize; 2]> {
        let [hp, wp] = self.padded();
        let s = self.stride;
        (hp >= 3 && wp >= 3 && (s == 1 || s == 2)).then(|| [(hp - 3) / s + 1, (wp - 3) / s + 1])
    }
}

/// The op, taps and buffers sized at load.
#[derive(Clone)]
pub(super) struct Depthwise3x3 {
    geometry: Geometry,
    out: [usize; 2],
    /// Per channel the nine taps, row by row.
    taps: Arc<Vec<[f32; 9]>>,
    bias: Arc<Vec<f32>>,
    /// One run's padded plane (and at stride 2 its columns split), kept from run to run.
    scratch: Arc<Mutex<Vec<f32>>>,
}

impl std::fmt::Debug for Depthwise3x3 {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "Depthwise3x3({:?})", self.geometry)
    }
}

impl PartialEq for Depthwise3x3 {
    fn eq(&self, other: &Self) -> bool {
        self.geometry == other.geometry && Arc::ptr_eq(&self.taps, &other.taps)
    }
}
impl Eq for Depthwise3x3 {}

impl Depthwise3x3 {
    /// `weights` `[c, 1, 3, 3]`, `bias` one per channel; `None` when they disagree with the
    /// geometry or it has no output.
    fn new(geometry: Geometry, weights: &[f32], bias: &[f32]) -> Option<Self> {
        let out = geometry.output()?;
        let c = geometry.c;
        if c == 0 || weights.len() != 9 * c || bias.len() != c {
            return None;
        }
        let taps = weights
            .chunks_exact(9)
            .map(|t| t.try_into().expect("nine taps"))
            .collect();
        let [hp, wp] = geometry.padded();
        // Stride 2: the even and odd columns of each padded row side by side.
        let scratch = hp * (wp + 1);
        Some(Self {
            out,
            taps: Arc::new(taps),
            bias: Arc::new(bias.to_vec()),
            scratch: Arc::new(Mutex::new(vec![0.0; scratch])),
            geometry,
        })
    }

    /// The input `[c, h, w]` and output `[c, oh, ow]` of one image.
    fn image_dims(&self) -> ([usize; 3], [usize; 3]) {
        let (g, [oh, ow]) = (&self.geometry, self.out);
        ([g.c, g.h, g.w], [g.c, oh, ow])
    }

    /// One `[c, h, w]` image into `[c, oh, ow]`.
    fn convolve(&self, input: &[f32], output: &mut [f32]) -> TractResult<()> {
        self.convolve_on(RowKernel::here(), input, output)
    }

    fn convolve_on(&self, row_kernel: RowKernel, input: &[f32], output: &mut [f32]) -> TractResult<()> {
        let g = &self.geometry;
        let [oh, ow] = self.out;
        let [hp, wp] = g.padded();
        let mut plane = self
            .scratch
            .lock()
            .map_err(|_| format_err!("Depthwise3x3 scratch poisoned"))?;
        let [top, left, ..] = g.pads;
        // At stride 2 a padded row is kept as its even columns then its odd ones: tap `dx` of
        // output column `x` is then value `x + dx / 2` of the even half (dx = 0, 2) or `x` of
        // the odd half (dx = 1).
        let (row_len, odd_half) = if g.stride == 1 {
            (wp, 0)
        } else {
            (wp + 1, wp.div_ceil(2))
        };
        let plane = &mut plane[..hp * row_len];
        let tap_start = |dx: usize| match g.stride {
            1 => dx,
            _ if dx % 2 == 1 => odd_half,
            _ => dx / 2,
        };
        for ((values, result), (taps, &bias)) in input
            .chunks_exact(g.h * g.w)
            .zip(output.chunks_exact_mut(oh * ow))
            .zip(self.taps.iter().zip(self.bias.iter()))
        {
            plane.fill(0.0);
            for (y, row) in values.chunks_exact(g.w).enumerate() {
                let padded = &mut plane[(y + top) * row_len..][..row_len];
                if g.stride == 1 {
                    padded[left..left + g.w].copy_from_slice(row);
                } else {
                    let (even, odd) = padded.split_at_mut(odd_half);
                    split_columns(row, left, even, odd);
                }
            }
            for (oy, out_row) in result.chunks_exact_mut(ow).enumerate() {
                // A plain loop: `array::from_fn`'s closure stayed a call at our opt-level.
                let mut rows: [&[f32]; 9] = [&[]; 9];
                for (t, row) in rows.iter_mut().enumerate() {
                    let start = (oy * g.stride + t / 3) * row_len + tap_start(t % 3);
                    *row = &plane[start..start + ow];
                }
                row_kernel.run(&rows, taps, bias, out_row);
            }
        }
        Ok(())
    }
}

/// Input row `row` at padded column `left` onwards, its even padded columns into `even` and its
/// odd ones into `odd` (padded column `c` at `c / 2` of its half): in pairs, which vectorise.
pub(super) fn split_columns(row: &[f32], left: usize, even: &mut [f32], odd: &mut [f32]) {
    let (row, first) = match row.split_first() {
        Some((&v, rest)) if left % 2 == 1 => {
            odd[left / 2] = v;
            (rest, left.div_ceil(2))
        }
        _ => (row, left / 2),
    };
    let pairs = row.chunks_exact(2);
    if let [last] = pairs.remainder() {
        even[first + row.len() / 2] = *last;
    }
    for ((e, o), pair) in even[first..].iter_mut().zip(&mut odd[first..]).zip(pairs) {
        *e = pair[0];
        *o = pair[1];
    }
}

/// One output row: `out[x] = bias + Σ_t taps[t] · rows[t][x]`, the taps in order.
#[derive(Debug, Clone, Copy)]
enum RowKernel {
    /// Eight outputs a register, the nine taps' FMAs on them, the row's end masked.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// The bias, then each tap's row added over the output row (slice loops that vectorise
    /// on every target: NEON on the board).
    Portable,
}

impl RowKernel {
    fn here() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return RowKernel::Avx2;
        }
        RowKernel::Portable
    }

    /// Every `rows[t]` holds `out.len()` values.
    #[inline]
    fn run(self, rows: &[&[f32]; 9], taps: &[f32; 9], bias: f32, out: &mut [f32]) {
        assert!(
            rows.iter().all(|r| r.len() == out.len()),
            "rows as long as the output"
        );
        match self {
            // Safety: the CPU has AVX2 and FMA (`here`), every row as long as `out` (above).
            #[cfg(target_arch = "x86_64")]
            RowKernel::Avx2 => unsafe { avx2_row(rows, taps, bias, out) },
            RowKernel::Portable => {
                out.fill(bias);
                for (&tap, row) in taps.iter().zip(rows) {
                    for (o, &v) in out.iter_mut().zip(row.iter()) {
                        *o += tap * v;
                    }
                }
            }
        }
    }
}

/// # Safety
/// AVX2 and FMA present; every `rows[t]` at least `out.len()` long.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn avx2_row(rows: &[&[f32]; 9], taps: &[f32; 9], bias: f32, out: &mut [f32]) {
    use std::arch::x86_64::*;
    let n = out.len();
    let mut t = [_mm256_setzero_ps(); 9];
    let mut src = [std::ptr::null::<f32>(); 9];
    for i in 0..9 {
        t[i] = _mm256_set1_ps(taps[i]);
        src[i] = rows[i].as_ptr();
    }
    let b = _mm256_set1_ps(bias);
    let dst = out.as_mut_ptr();
    let mut x = 0;
    let all = _mm256_set1_epi32(-1);
    // `lddqu`, masked stores and `wrapping_add` rather than `loadu`, `storeu` and `add`: those
    // carry precondition checks in a build with debug assertions (ours), which kept every
    // value on the stack and ran the loop at a quarter speed.
    // Safety (all below): loads and stores at `x..x + 16` below `n`, or masked to it.
    unsafe {
        let load = |p: *const f32| _mm256_castsi256_ps(_mm256_lddqu_si256(p.cast()));
        while x + 16 <= n {
            let (mut s0, mut s1) = (b, b);
            for i in 0..9 {
                let p = src[i].wrapping_add(x);
                s0 = _mm256_fmadd_ps(t[i], load(p), s0);
                s1 = _mm256_fmadd_ps(t[i], load(p.wrapping_add(8)), s1);
            }
            _mm256_maskstore_ps(dst.wrapping_add(x), all, s0);
            _mm256_maskstore_ps(dst.wrapping_add(x + 8), all, s1);
            x += 16;
        }
        while x < n {
            let lanes = (n - x).min(8);
            let mask = _mm256_cmpgt_epi32(
                _mm256_set1_epi32(lanes as i32),
                _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            );
            let mut s = b;
            for i in 0..9 {
                s = _mm256_fmadd_ps(t[i], _mm256_maskload_ps(src[i].wrapping_add(x), mask), s);
            }
            _mm256_maskstore_ps(dst.wrapping_add(x), mask, s);
            x += lanes;
        }
    }
}

// Safety: `convolve` writes every value of each image's output (every channel, row and
// column).
super::image_convolution_op!(Depthwise3x3, "Depthwise3x3");

#[cfg(test)]
mod tests {
    use super::super::testing::{assert_close, uniform};
    use super::*;

    /// The convolution as its definition says, in plain loops.
    fn reference(g: &Geometry, input: &[f32], weights: &[f32], bias: &[f32]) -> Vec<f32> {
        let [oh, ow] = g.output().unwrap();
        let mut out = vec![0f32; g.c * oh * ow];
        for c in 0..g.c {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut sum = f64::from(bias[c]);
                    for dy in 0..3 {
                        for dx in 0..3 {
                            let y = (oy * g.stride + dy) as isize - g.pads[0] as isize;
                            let x = (ox * g.stride + dx) as isize - g.pads[1] as isize;
                            if (0..g.h as isize).contains(&y) && (0..g.w as isize).contains(&x) {
                                let v = input[(c * g.h + y as usize) * g.w + x as usize];
                                sum += f64::from(weights[c * 9 + dy * 3 + dx]) * f64::from(v);
                            }
                        }
                    }
                    out[(c * oh + oy) * ow + ox] = sum as f32;
                }
            }
        }
        out
    }

    /// Stride 1 padded all round, stride 2 padded bottom-right only (as TensorFlow's SAME
    /// writes it), odd and even widths, unpadded: each within f32 rounding of the definition.
    #[test]
    fn depthwise_convolutions_give_the_definitions_values() {
        let mut rng = crate::rng::SplitMix64::new(5);
        for (c, h, w, stride, pads) in [
            (16, 9, 12, 1, [1, 1, 1, 1]),
            (8, 10, 10, 2, [0, 0, 1, 1]),
            (4, 7, 9, 2, [0, 0, 1, 1]),
            (3, 6, 5, 1, [0, 0, 0, 0]),
            (5, 5, 8, 2, [1, 1, 1, 1]),
            (2, 4, 37, 1, [1, 1, 1, 1]),
            (2, 4, 38, 2, [0, 0, 1, 1]),
        ] {
            let g = Geometry {
                c,
                h,
                w,
                stride,
                pads,
            };
            let mut random = |n: usize| uniform(&mut rng, n);
            let (input, weights, bias) = (random(c * h * w), random(9 * c), random(c));
            let op = Depthwise3x3::new(g.clone(), &weights, &bias).unwrap();
            let [oh, ow] = g.output().unwrap();
            let expected = reference(&g, &input, &weights, &bias);
            for kernel in [RowKernel::Portable, RowKernel::here()] {
                let mut got = vec![f32::NAN; c * oh * ow];
                op.convolve_on(kernel, &input, &mut got).unwrap();
                assert_close(&got, &expected, 1e-5, &format!("{g:?} on {kernel:?}"));
            }
        }
    }

    #[test]
    fn shapes_that_disagree_are_refused() {
        let g = Geometry {
            c: 4,
            h: 5,
            w: 5,
            stride: 1,
            pads: [1; 4],
        };
        assert!(Depthwise3x3::new(g.clone(), &[0.0; 36], &[0.0; 4]).is_some());
        assert!(Depthwise3x3::new(g.clone(), &[0.0; 35], &[0.0; 4]).is_none());
        assert!(Depthwise3x3::new(g.clone(), &[0.0; 36], &[0.0; 3]).is_none());
        let tiny = Geometry {
            h: 1,
            w: 1,
            pads: [0; 4],
            ..g.clone()
        };
        assert!(Depthwise3x3::new(tiny, &[0.0; 36], &[0.0; 4]).is_none());
        let stride3 = Geometry { stride: 3, ..g };
        assert!(Depthwise3x3::new(stride3, &[0.0; 36], &[0.0; 4]).is_none());
    }
}
