//! The tiles of [`crate::infer::tract_ops::bf16_conv::Bf16Conv`]: weights split into bf16 high and low parts at load, a
//! block of gathered patches, and the product `tdpbf16ps` (16 × 32 bf16 by 32 × 16 bf16 into
//! 16 × 16 f32 in one instruction; Rust has no stable AMX intrinsics, hence `asm!`).

/// Output channels, or pixels, of one tile.
pub const TILE: usize = 16;
/// Tap pairs in one chunk of a patch: a tile row of 32 bf16.
pub const CHUNK_PAIRS: usize = 16;
/// bf16 values of one chunk of a block: 16 pair rows × 2 tiles of 16 pixels × 2 values.
const CHUNK_VALUES: usize = CHUNK_PAIRS * 2 * TILE * 2;

/// `x` rounded to the nearest bf16 (ties to even), as its bits.
fn bf16(x: f32) -> u16 {
    let bits = x.to_bits();
    (bits.wrapping_add(0x7FFF + ((bits >> 16) & 1)) >> 16) as u16
}

/// `x` as the nearest bf16 and the nearest bf16 to what that leaves: their sum is `x` to 2⁻¹⁶
/// of its size.
pub fn split(x: f32) -> (u16, u16) {
    let high = bf16(x);
    (high, bf16(x - f32::from_bits(u32::from(high) << 16)))
}

/// The weights as tile rows: per output channel, `chunks · 32` bf16 (tap pairs side by side,
/// zeros past the patch), high and low parts; the bias as one 16 × 16 tile per 16 channels
/// (row `i` channel `i`'s bias), which the sums start from.
// Read by the x86-64 tiles only (elsewhere the op is never swapped in).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub struct SplitWeights {
    pub c_out: usize,
    pub chunks: usize,
    high: Vec<u16>,
    low: Vec<u16>,
    bias_tiles: Vec<f32>,
}

impl SplitWeights {
    /// `weight(co, pair, second)`: channel `co`'s weight at value `second` (0 or 1) of tap
    /// pair `pair < pairs`.
    pub fn new(
        c_out: usize,
        pairs: usize,
        weight: impl Fn(usize, usize, usize) -> f32,
        bias: &[f32],
    ) -> Self {
        let chunks = pairs.div_ceil(CHUNK_PAIRS);
        let row_len = chunks * CHUNK_PAIRS * 2;
        let (mut high, mut low) = (vec![0; c_out * row_len], vec![0; c_out * row_len]);
        for co in 0..c_out {
            for pair in 0..pairs {
                for second in 0..2 {
                    let at = co * row_len + 2 * pair + second;
                    (high[at], low[at]) = split(weight(co, pair, second));
                }
            }
        }
        let bias_tiles = bias.iter().flat_map(|&b| [b; TILE]).collect();
        Self {
            c_out,
            chunks,
            high,
            low,
            bias_tiles,
        }
    }

    #[cfg(target_arch = "x86_64")]
    fn row_len(&self) -> usize {
        self.chunks * CHUNK_PAIRS * 2
    }
}

/// Two tiles of pixels' patches in the order the product reads them, high and low parts:
/// chunk `kc`, pair row `r`, pixel `j` of 32, value `v` at `kc·1024 + r·64 + 2j + v`. Rows past
/// the patch stay zero (a zero weight times a NaN would not be zero).
pub struct Block {
    high: Vec<u16>,
    low: Vec<u16>,
}

impl Block {
    pub fn new(chunks: usize) -> Self {
        Self {
            high: vec![0; chunks * CHUNK_VALUES],
            low: vec![0; chunks * CHUNK_VALUES],
        }
    }

    /// The patches of two tiles of 16 pixels, each along one output row, whose first pixel's
    /// first input value is `firsts[t]` in the planes: tap pair `i` of pixel `j` is the two
    /// values at `firsts[t] + offsets[i] + 2j` (stride 2 across), so a tile's pair row is 32
    /// consecutive values.
    pub fn gather(
        &mut self,
        high: &[u16],
        low: &[u16],
        offsets: &[usize],
        firsts: [usize; 2],
    ) -> Result<(), String> {
        let row = 2 * TILE;
        for (t, first) in firsts.into_iter().enumerate() {
            for (pair, &offset) in offsets.iter().enumerate() {
                let from = first + offset;
                let to = (pair / CHUNK_PAIRS) * CHUNK_VALUES + (pair % CHUNK_PAIRS) * 2 * row + t * row;
                let (Some(h), Some(l)) = (high.get(from..from + row), low.get(from..from + row)) else {
                    return Err(format!("tap pair {pair} at {from} lies past the planes"));
                };
                self.high[to..to + row].copy_from_slice(h);
                self.low[to..to + row].copy_from_slice(l);
            }
        }
        Ok(())
    }
}

/// Every output channel of every pixel, plus the bias, into `output` (`[c_out][pixels]`): for
/// each 32 pixels in turn `gather` fills the block with their patches (its arguments: the block
/// and which 32), then the tiles multiply it.
pub fn multiply(
    w: &SplitWeights,
    block: &mut Block,
    output: &mut [f32],
    pixels: usize,
    mut gather: impl FnMut(&mut Block, usize) -> Result<(), String>,
) -> Result<(), String> {
    if !crate::infer::cpu::amx_bf16() {
        return Err("this CPU has no AMX-BF16".into());
    }
    let fits = w.c_out.is_multiple_of(TILE)
        && block.high.len() == w.chunks * CHUNK_VALUES
        && pixels.is_multiple_of(2 * TILE)
        && output.len() >= w.c_out * pixels;
    if !fits {
        return Err(format!("{} channels × {pixels} pixels do not fit", w.c_out));
    }
    // Safety: AMX-BF16 is available and granted (checked above).
    let _tiles = unsafe { tiles::Configured::new() };
    for b in 0..pixels / (2 * TILE) {
        gather(block, b)?;
        // Safety: the tiles are configured; every tile load lies inside the weights, bias
        // tiles and block, every store inside `output` (checked above).
        unsafe { tiles::multiply(w, block, output, pixels, 2 * TILE * b) };
    }
    Ok(())
}

#[cfg(target_arch = "x86_64")]
mod tiles {
    use crate::infer::tract_ops::bf16_conv::amx::{Block, SplitWeights, CHUNK_VALUES, TILE};
    use std::arch::asm;

    /// Palette 1, all eight tiles 16 rows × 64 bytes.
    #[repr(C, align(64))]
    struct TileConfig([u8; 64]);

    /// The tiles configured until this is dropped.
    pub struct Configured;

    impl Configured {
        /// # Safety
        /// AMX-BF16 must be available and its state granted.
        pub unsafe fn new() -> Self {
            let mut config = TileConfig([0; 64]);
            config.0[0] = 1;
            for t in 0..8 {
                config.0[16 + 2 * t] = 64;
                config.0[48 + t] = TILE as u8;
            }
            unsafe { asm!("ldtilecfg [{}]", in(reg) config.0.as_ptr(), options(nostack, readonly)) };
            Self
        }
    }

    impl Drop for Configured {
        fn drop(&mut self) {
            // Safety: the tiles were configured by `new`.
            unsafe { asm!("tilerelease", options(nostack, nomem)) };
        }
    }

    /// # Safety
    /// The tiles [`Configured`]; the rest as [`crate::infer::tract_ops::bf16_conv::amx::multiply`] checks it.
    pub unsafe fn multiply(w: &SplitWeights, block: &Block, output: &mut [f32], pixels: usize, q0: usize) {
        let weight_stride = w.row_len() * 2;
        let pixel_stride = 2 * TILE * 2 * 2;
        let out_stride = pixels * 4;
        // Channels in pairs of tiles, then a last single tile of 16 (the face mesh's 16).
        let paired = w.c_out / (2 * TILE) * (2 * TILE);
        unsafe {
            for n0 in (0..paired).step_by(2 * TILE) {
                let bias = w.bias_tiles.as_ptr().add(n0 * TILE);
                asm!(
                    "tileloadd tmm0, [{a} + {s}*1]",
                    "tileloadd tmm1, [{a} + {s}*1]",
                    "tileloadd tmm2, [{b} + {s}*1]",
                    "tileloadd tmm3, [{b} + {s}*1]",
                    a = in(reg) bias,
                    b = in(reg) bias.add(TILE * TILE),
                    s = in(reg) TILE * 4,
                    options(nostack, readonly),
                );
                let high = w.high.as_ptr().add(n0 * w.row_len());
                let low = w.low.as_ptr().add(n0 * w.row_len());
                for kc in 0..w.chunks {
                    let (wh, wl) = (high.add(kc * 32), low.add(kc * 32));
                    let (xh, xl) = (
                        block.high.as_ptr().add(kc * CHUNK_VALUES),
                        block.low.as_ptr().add(kc * CHUNK_VALUES),
                    );
                    // high · high, high weights · low values, low weights · high values.
                    asm!(
                        "tileloadd tmm4, [{wh0} + {ws}*1]",
                        "tileloadd tmm5, [{wh1} + {ws}*1]",
                        "tileloadd tmm6, [{xh0} + {xs}*1]",
                        "tileloadd tmm7, [{xh1} + {xs}*1]",
                        "tdpbf16ps tmm0, tmm4, tmm6",
                        "tdpbf16ps tmm1, tmm4, tmm7",
                        "tdpbf16ps tmm2, tmm5, tmm6",
                        "tdpbf16ps tmm3, tmm5, tmm7",
                        "tileloadd tmm6, [{xl0} + {xs}*1]",
                        "tileloadd tmm7, [{xl1} + {xs}*1]",
                        "tdpbf16ps tmm0, tmm4, tmm6",
                        "tdpbf16ps tmm1, tmm4, tmm7",
                        "tdpbf16ps tmm2, tmm5, tmm6",
                        "tdpbf16ps tmm3, tmm5, tmm7",
                        "tileloadd tmm4, [{wl0} + {ws}*1]",
                        "tileloadd tmm5, [{wl1} + {ws}*1]",
                        "tileloadd tmm6, [{xh0} + {xs}*1]",
                        "tileloadd tmm7, [{xh1} + {xs}*1]",
                        "tdpbf16ps tmm0, tmm4, tmm6",
                        "tdpbf16ps tmm1, tmm4, tmm7",
                        "tdpbf16ps tmm2, tmm5, tmm6",
                        "tdpbf16ps tmm3, tmm5, tmm7",
                        wh0 = in(reg) wh,
                        wh1 = in(reg) wh.add(TILE * w.row_len()),
                        wl0 = in(reg) wl,
                        wl1 = in(reg) wl.add(TILE * w.row_len()),
                        xh0 = in(reg) xh,
                        xh1 = in(reg) xh.add(2 * TILE),
                        xl0 = in(reg) xl,
                        xl1 = in(reg) xl.add(2 * TILE),
                        ws = in(reg) weight_stride,
                        xs = in(reg) pixel_stride,
                        options(nostack, readonly),
                    );
                }
                let o = output.as_mut_ptr().add(n0 * pixels + q0);
                asm!(
                    "tilestored [{o0} + {s}*1], tmm0",
                    "tilestored [{o1} + {s}*1], tmm1",
                    "tilestored [{o2} + {s}*1], tmm2",
                    "tilestored [{o3} + {s}*1], tmm3",
                    o0 = in(reg) o,
                    o1 = in(reg) o.add(TILE),
                    o2 = in(reg) o.add(TILE * pixels),
                    o3 = in(reg) o.add(TILE * pixels + TILE),
                    s = in(reg) out_stride,
                    options(nostack),
                );
            }
            if paired < w.c_out {
                let n0 = paired;
                asm!(
                    "tileloadd tmm0, [{a} + {s}*1]",
                    "tileloadd tmm1, [{a} + {s}*1]",
                    a = in(reg) w.bias_tiles.as_ptr().add(n0 * TILE),
                    s = in(reg) TILE * 4,
                    options(nostack, readonly),
                );
                for kc in 0..w.chunks {
                    let at = n0 * w.row_len() + kc * 32;
                    let (xh, xl) = (
                        block.high.as_ptr().add(kc * CHUNK_VALUES),
                        block.low.as_ptr().add(kc * CHUNK_VALUES),
                    );
                    asm!(
                        "tileloadd tmm4, [{wh} + {ws}*1]",
                        "tileloadd tmm5, [{wl} + {ws}*1]",
                        "tileloadd tmm6, [{xh0} + {xs}*1]",
                        "tileloadd tmm7, [{xh1} + {xs}*1]",
                        "tdpbf16ps tmm0, tmm4, tmm6",
                        "tdpbf16ps tmm1, tmm4, tmm7",
                        "tdpbf16ps tmm0, tmm5, tmm6",
                        "tdpbf16ps tmm1, tmm5, tmm7",
                        "tileloadd tmm6, [{xl0} + {xs}*1]",
                        "tileloadd tmm7, [{xl1} + {xs}*1]",
                        "tdpbf16ps tmm0, tmm4, tmm6",
                        "tdpbf16ps tmm1, tmm4, tmm7",
                        wh = in(reg) w.high.as_ptr().add(at),
                        wl = in(reg) w.low.as_ptr().add(at),
                        xh0 = in(reg) xh,
                        xh1 = in(reg) xh.add(2 * TILE),
                        xl0 = in(reg) xl,
                        xl1 = in(reg) xl.add(2 * TILE),
                        ws = in(reg) weight_stride,
                        xs = in(reg) pixel_stride,
                        options(nostack, readonly),
                    );
                }
                let o = output.as_mut_ptr().add(n0 * pixels + q0);
                asm!(
                    "tilestored [{o0} + {s}*1], tmm0",
                    "tilestored [{o1} + {s}*1], tmm1",
                    o0 = in(reg) o,
                    o1 = in(reg) o.add(TILE),
                    s = in(reg) out_stride,
                    options(nostack),
                );
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod tiles {
    use crate::infer::tract_ops::bf16_conv::amx::{Block, SplitWeights};

    pub struct Configured;

    impl Configured {
        pub unsafe fn new() -> Self {
            unreachable!("AMX is x86-64 only and never reported available here")
        }
    }

    pub unsafe fn multiply(_: &SplitWeights, _: &Block, _: &mut [f32], _: usize, _: usize) {
        unreachable!("AMX is x86-64 only and never reported available here")
    }
}
