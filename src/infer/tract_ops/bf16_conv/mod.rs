//! An f32 convolution as three bf16 products on AMX tiles: with `xh = bf16(x)`, `xl = bf16(x −
//! xh)` (and the same for the weights), `x · w ≈ xh·wh + xh·wl + xl·wh`, summed in f32 by
//! `tdpbf16ps`. Each value keeps 16 of f32's 24 significant bits, so the sums agree with f32 to
//! ~1e-5 of the output's scale, far inside what the int8 layers after it round away; one bf16
//! product alone would keep 8. tract runs ETH-XGaze's first convolution (7×7 stride 2 over the
//! RGB face, 118 M multiply-adds) at about one AVX-512 FMA a cycle, 3.3 of the network's 10.8
//! ms on one thread (docs/PERFORMANCE.md).
//!
//! The layout makes the patches cheap to gather: the padded input is kept as bf16 rows, and
//! along a row at stride 2 the two taps `dx = 2p, 2p + 1` of sixteen consecutive output pixels
//! are 32 consecutive values — one tile row, copied whole. So a patch is ordered (channel,
//! kernel row, tap pair), each pair's second tap past the kernel's width a zero weight.

mod amx;

use amx::{Block, SplitWeights, TILE};
use std::sync::Mutex;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::{args_1, as_op, op_as_typed_op, op_out_of_plan};

/// Replaces by [`Bf16Conv`] every convolution it covers, where this CPU has AMX-BF16 (elsewhere
/// tract keeps them all). Returns how many.
pub(super) fn swap_bf16_convs(model: &mut TypedModel) -> TractResult<usize> {
    if !crate::infer::cpu::amx_bf16() {
        return Ok(0);
    }
    super::swap_each(model, bf16_conv)
}

/// The [`Bf16Conv`] that computes what `node` does, when there is one: an f32 convolution over
/// a `[n, c, h, w]` image with constant weights and bias, one group, no dilation, stride 2
/// across, outputs in whole tiles (16 pixels a row, 32 pixels in all, 16 channels).
fn bf16_conv(model: &TypedModel, node: &TypedNode) -> TractResult<Option<Bf16Conv>> {
    let Some(conv) = super::const_conv(model, node)? else {
        return Ok(None);
    };
    if conv.group != 1 {
        return Ok(None);
    }
    let [c_in, h, w] = conv.image;
    let geometry = Geometry {
        c_in,
        h,
        w,
        kernel: conv.kernel,
        strides: conv.strides,
        pads: conv.pads,
    };
    Ok(Bf16Conv::new(geometry, &conv.weights, &conv.bias))
}

use super::ConvGeometry as Geometry;

/// The op, weights split and buffers sized at load.
#[derive(Clone)]
pub(super) struct Bf16Conv {
    geometry: Geometry,
    out: [usize; 2],
    weights: Arc<SplitWeights>,
    /// Rows and columns of one padded input plane (bf16).
    plane: [usize; 2],
    /// Each tap pair's first value from an output pixel's first input value, in a plane set.
    pair_offsets: Arc<Vec<usize>>,
    /// One run's buffers, kept from run to run (a plan runs its nodes one at a time).
    scratch: Arc<Mutex<Scratch>>,
}

struct Scratch {
    /// The padded input in bf16, high and low parts: `[c][row][column]`, pads zero.
    high: Vec<u16>,
    low: Vec<u16>,
    block: Block,
}

impl std::fmt::Debug for Bf16Conv {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "Bf16Conv({:?} → {} channels)",
            self.geometry, self.weights.c_out
        )
    }
}

impl PartialEq for Bf16Conv {
    fn eq(&self, other: &Self) -> bool {
        self.geometry == other.geometry && Arc::ptr_eq(&self.weights, &other.weights)
    }
}
impl Eq for Bf16Conv {}

impl Bf16Conv {
    /// `weights` `[c_out, c_in, kh, kw]`, `bias` one per output channel. `None` for a shape the
    /// tiles do not cover (see [`swap_bf16_convs`]).
    fn new(geometry: Geometry, weights: &[f32], bias: &[f32]) -> Option<Self> {
        let [oh, ow] = geometry.output()?;
        let [kh, kw] = geometry.kernel;
        let c_out = bias.len();
        let c = geometry.c_in;
        let covered = geometry.strides[1] == 2
            && ow.is_multiple_of(TILE)
            && (oh * ow).is_multiple_of(2 * TILE)
            && c_out.is_multiple_of(TILE)
            && c > 0
            && weights.len() == c_out * c * kh * kw;
        if !covered {
            return None;
        }
        // A tile row reads 2·TILE values from an output row's first pixel: the last pixels'
        // last pair must lie inside the row, past the padding if need be.
        let pairs_per_row = kw.div_ceil(2);
        let hp = geometry.h + geometry.pads[0] + geometry.pads[2];
        let wp = (geometry.w + geometry.pads[1] + geometry.pads[3])
            .max(2 * (ow - TILE) + 2 * (pairs_per_row - 1) + 2 * TILE)
            .next_multiple_of(2);
        let pair_offsets: Vec<usize> = (0..c)
            .flat_map(|ch| {
                (0..kh).flat_map(move |dy| (0..pairs_per_row).map(move |p| (ch * hp + dy) * wp + 2 * p))
            })
            .collect();
        let weight = |co: usize, pair: usize, second: usize| {
            let (ch, rest) = (pair / (kh * pairs_per_row), pair % (kh * pairs_per_row));
            let (dy, dx) = (rest / pairs_per_row, 2 * (rest % pairs_per_row) + second);
            if dx < kw {
                weights[((co * c + ch) * kh + dy) * kw + dx]
            } else {
                0.0
            }
        };
        let split = SplitWeights::new(c_out, pair_offsets.len(), weight, bias);
        let chunks = split.chunks;
        Some(Self {
            out: [oh, ow],
            plane: [hp, wp],
            scratch: Arc::new(Mutex::new(Scratch {
                high: vec![0; c * hp * wp],
                low: vec![0; c * hp * wp],
                block: Block::new(chunks),
            })),
            weights: Arc::new(split),
            pair_offsets: Arc::new(pair_offsets),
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
        let g = &self.geometry;
        let [hp, wp] = self.plane;
        let [oh, ow] = self.out;
        let mut scratch = self
            .scratch
            .lock()
            .map_err(|_| format_err!("Bf16Conv scratch poisoned"))?;
        let Scratch { high, low, block } = &mut *scratch;
        for (ch, values) in input.chunks_exact(g.h * g.w).enumerate() {
            for (y, row) in values.chunks_exact(g.w).enumerate() {
                let at = (ch * hp + y + g.pads[0]) * wp + g.pads[1];
                split_row(row, &mut high[at..at + g.w], &mut low[at..at + g.w]);
            }
        }
        let sy = g.strides[0];
        let first_value = |tile: usize| {
            let (oy, ox) = ((tile * TILE) / ow, (tile * TILE) % ow);
            oy * sy * wp + 2 * ox
        };
        let pixels = oh * ow;
        amx::multiply(&self.weights, block, output, pixels, |block, b| {
            block.gather(high, low, &self.pair_offsets, [2 * b, 2 * b + 1].map(first_value))
        })
        .map_err(|e| format_err!("Bf16Conv: {e}"))?;
        Ok(())
    }
}

/// Each value of `row` split into its nearest bf16 and the nearest bf16 to what is left.
fn split_row(row: &[f32], high: &mut [u16], low: &mut [u16]) {
    for ((&x, h), l) in row.iter().zip(high).zip(low) {
        (*h, *l) = amx::split(x);
    }
}

// Safety: `convolve` stores every tile of each image's output (every channel and pixel: both
// are whole tiles).
super::image_convolution_op!(Bf16Conv, "Bf16Conv");

#[cfg(test)]
mod tests;
