//! The integer matrix product at the heart of the fused convolution (`QuantConv`): `i8`
//! weights times `u8` activations into `i32`, one row per output channel and one column per
//! pixel, on Intel AMX tiles where the CPU has them, else AVX-512 VNNI, else AVX2, else a
//! portable loop: the same exact sums on each.
//!
//! The activations are read in AMX's "VNNI" order, four patch bytes of a pixel together: patch
//! byte `k` of pixel `q` lies at `base[koffs[k / 64] + (k % 64 / 4) · group_stride + 4q + k % 4]`.
//! For a stride-1 convolution over an image stored as planes of four channels, that is the image
//! itself (no patch matrix is built); the output comes out channel by channel, as NCHW wants.

use std::ops::Range;

/// Patch bytes in one chunk: one weight tile row, sixteen activation tile rows of four.
pub const CHUNK: usize = 64;
const TILE: usize = 16;
/// Output channels and pixels one AMX block covers (2 × 2 tiles).
pub const BLOCK: usize = 2 * TILE;
/// Patch bytes of one pixel side by side in a tile row.
pub const GROUP: usize = 4;

/// Where the activations lie (see the module's doc).
pub struct Columns<'a> {
    pub base: &'a [u8],
    pub group_stride: usize,
    pub koffs: &'a [usize],
}

impl Columns<'_> {
    /// Whether `count` pixels of every chunk lie inside `base`.
    fn fits(&self, count: usize) -> bool {
        let last = self.koffs.iter().max().copied().unwrap_or(0);
        count == 0 || last + (CHUNK / GROUP - 1) * self.group_stride + count * GROUP <= self.base.len()
    }
}

/// Weights as the kernels read them: `w - centre`, one row of `chunks * 64` patch values per
/// output channel, padded with zeros: as `i8` for AMX, VNNI, AVX2's narrow kernel and the
/// portable loop, widened to `i16` for AVX2's general one (whose exact product takes 16-bit pairs).
pub struct PackedWeights {
    pub c_out: usize,
    pub chunks: usize,
    /// The kernel they are packed for: AVX2's narrow one wherever the weights allow it.
    pub kernel: Kernel,
    /// What each raw weight is shifted by: the kernels sum `(w - centre) · x`. 128 (exact for
    /// any `u8`), or for the narrow kernel the centre that leaves the fewest outliers.
    pub centre: i32,
    rows: Vec<i8>,
    /// Read by the AVX2 kernel only (x86-64).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    wide: Vec<i16>,
    /// The narrow kernel's weights farther than [`NARROW_REACH`] from the centre: their rows
    /// hold the nearest value in reach, and what is left is added by [`add_outliers`].
    outliers: Vec<Outlier>,
}

/// What a clamped weight left out: `rest · x(k, q)` belongs to channel `co`'s sums.
struct Outlier {
    co: usize,
    k: usize,
    rest: i32,
}

/// How far a weight may lie from its centre for `vpmaddubsw` to be exact: two products of
/// `255 · 64` add up to 32 640, inside `i16`.
const NARROW_REACH: i32 = 64;
/// At most one weight in this many may lie out of reach for the narrow kernel: each costs a
/// pass over the pixels (ETH-XGaze's dynamic int8 has one in 250 at worst, one in 5 000 overall).
const OUTLIERS_PER: usize = 64;

impl PackedWeights {
    /// `weight(co, k)` for `k < k_len` is the raw `u8` weight of channel `co` at patch byte `k`;
    /// packed for `kernel`, or for AVX2 its narrow kernel where few enough weights lie out of
    /// its reach (the bell of trained weights: their range is set by a handful).
    pub fn new(c_out: usize, k_len: usize, kernel: Kernel, weight: impl Fn(usize, usize) -> u8) -> Self {
        let chunks = k_len.div_ceil(CHUNK);
        let k_pad = chunks * CHUNK;
        let mut histogram = [0usize; 256];
        for co in 0..c_out {
            for k in 0..k_len {
                histogram[usize::from(weight(co, k))] += 1;
            }
        }
        // The centre whose reach holds the most weights.
        let held = |c: i32| -> usize {
            let lo = (c - NARROW_REACH).max(0) as usize;
            let hi = (c + NARROW_REACH).min(255) as usize;
            histogram[lo..=hi].iter().sum()
        };
        let (best, held_best) = (0..256)
            .map(|c| (c, held(c)))
            .fold((128, 0), |b, h| if h.1 > b.1 { h } else { b });
        let narrow = (c_out * k_len - held_best) * OUTLIERS_PER <= c_out * k_len;
        let kernel = match kernel {
            Kernel::Avx2 | Kernel::Avx2Narrow if narrow => Kernel::Avx2Narrow,
            Kernel::Avx2Narrow => Kernel::Avx2,
            other => other,
        };
        let centre = if kernel == Kernel::Avx2Narrow { best } else { 128 };
        let reach = if kernel == Kernel::Avx2Narrow {
            NARROW_REACH
        } else {
            i32::MAX
        };
        let mut outliers = Vec::new();
        let mut centred = |co: usize, k: usize| -> i32 {
            if k >= k_len {
                return 0;
            }
            let v = i32::from(weight(co, k)) - centre;
            let held = v.clamp(-reach, reach);
            if held != v {
                outliers.push(Outlier {
                    co,
                    k,
                    rest: v - held,
                });
            }
            held
        };
        let values = (0..c_out).flat_map(|co| (0..k_pad).map(move |k| (co, k)));
        let (rows, wide) = if kernel == Kernel::Avx2 {
            (Vec::new(), values.map(|(co, k)| centred(co, k) as i16).collect())
        } else {
            (values.map(|(co, k)| centred(co, k) as i8).collect(), Vec::new())
        };
        Self {
            c_out,
            chunks,
            kernel,
            centre,
            rows,
            wide,
            outliers,
        }
    }

    fn row_len(&self) -> usize {
        self.chunks * CHUNK
    }
}

/// Which kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    Amx,
    /// AVX-512 VNNI's `vpdpbusd`: sixteen pixels' four `u8 × i8` products into `i32` a step,
    /// exact for any weights.
    Vnni,
    /// `vpmaddwd` on 16-bit pairs: exact for any weights.
    Avx2,
    /// `vpmaddubsw` on byte pairs, twice as many products a step: exact for weights within
    /// [`NARROW_REACH`] of their centre, the rest added apart (chosen at packing, where few
    /// weights lie farther; never asked for).
    Avx2Narrow,
    Portable,
}

impl Kernel {
    /// AMX when this CPU and kernel allow it, else VNNI, else AVX2, else the portable loop.
    pub fn best() -> Self {
        if amx::available() {
            Kernel::Amx
        } else if vnni::available() {
            Kernel::Vnni
        } else if avx2::available() {
            Kernel::Avx2
        } else {
            Kernel::Portable
        }
    }

    /// Every kernel this CPU runs (for the tests to compare).
    #[cfg(test)]
    pub fn here() -> Vec<Self> {
        let mut kernels = vec![Kernel::Portable];
        if avx2::available() {
            kernels.push(Kernel::Avx2);
        }
        if vnni::available() {
            kernels.push(Kernel::Vnni);
        }
        if amx::available() {
            kernels.push(Kernel::Amx);
        }
        kernels
    }

    /// Output channels the kernel takes at a time.
    pub fn rows(self) -> usize {
        match self {
            Kernel::Amx => BLOCK,
            Kernel::Vnni => vnni::ROWS,
            Kernel::Avx2 | Kernel::Avx2Narrow => avx2::ROWS,
            Kernel::Portable => 1,
        }
    }

    /// This kernel, or the portable loop where it cannot take `c_out` channels.
    pub fn for_channels(self, c_out: usize) -> Self {
        if c_out.is_multiple_of(self.rows()) {
            self
        } else {
            Kernel::Portable
        }
    }
}

/// `out[(co - channels.start) * count + q] = Σ_k (w(co, k) - centre) · a(k, q)` for `co` in
/// `channels` and `q < count`, on the kernel `w` is packed for (for the SIMD kernels `count` a
/// multiple of [`BLOCK`]; `channels` whole blocks of [`Kernel::rows`]). Disjoint channel
/// ranges may run side by side.
pub fn multiply(
    a: &Columns,
    w: &PackedWeights,
    channels: Range<usize>,
    count: usize,
    out: &mut [i32],
) -> Result<(), String> {
    if a.koffs.len() != w.chunks {
        return Err(format!(
            "{} chunks of activations for {} of weights",
            a.koffs.len(),
            w.chunks
        ));
    }
    if !a.fits(count) || out.len() < count * channels.len() {
        return Err(format!("{count} pixels do not fit the buffers"));
    }
    let rows = w.kernel.rows();
    let whole_rows = channels.start.is_multiple_of(rows) && channels.end.is_multiple_of(rows);
    if channels.end > w.c_out || !whole_rows {
        return Err(format!(
            "channels {channels:?} of {} in blocks of {rows}",
            w.c_out
        ));
    }
    let refused = |name: &str| Err(format!("{name} cannot take {count} pixels here"));
    match w.kernel {
        Kernel::Amx => {
            if !count.is_multiple_of(BLOCK) || !amx::available() {
                return refused("AMX");
            }
            // Safety: AMX is available and permitted (checked above), `channels` whole blocks
            // inside `w`; every tile load lies inside `a.base` (`fits`) and `w.rows`, every
            // store inside `out`.
            unsafe { amx::multiply(a, w, channels, count, out) };
        }
        Kernel::Vnni => {
            if !count.is_multiple_of(BLOCK) || !vnni::available() {
                return refused("VNNI");
            }
            // Safety: AVX-512 VNNI is available, `count` and `channels` are whole blocks
            // inside `w`; every load lies inside `a.base` (`fits`) and `w.rows`, every store
            // inside `out`.
            unsafe { vnni::multiply(a, w, channels, count, out) };
        }
        Kernel::Avx2 | Kernel::Avx2Narrow => {
            if !count.is_multiple_of(BLOCK) || !avx2::available() {
                return refused("AVX2");
            }
            // Safety: AVX2 is available, `count` and `channels` are whole blocks inside `w`,
            // the weights are packed for the kernel (`new` chose it); every load lies inside
            // `a.base` (`fits`), every store inside `out`.
            unsafe {
                if w.kernel == Kernel::Avx2 {
                    avx2::multiply(a, w, channels.clone(), count, out)
                } else {
                    avx2::multiply_narrow(a, w, channels.clone(), count, out)
                }
            };
            add_outliers(a, w, channels, count, out);
        }
        Kernel::Portable => portable(a, w, channels, count, out),
    }
    Ok(())
}

/// What the narrow kernel's clamped weights left out, added to their channels' sums.
fn add_outliers(a: &Columns, w: &PackedWeights, channels: Range<usize>, count: usize, out: &mut [i32]) {
    for o in w.outliers.iter().filter(|o| channels.contains(&o.co)) {
        let (chunk, byte) = (o.k / CHUNK, o.k % CHUNK);
        let group = &a.base[a.koffs[chunk] + (byte / GROUP) * a.group_stride..][..count * GROUP];
        let sums = &mut out[(o.co - channels.start) * count..][..count];
        for (sum, xs) in sums.iter_mut().zip(group.chunks_exact(GROUP)) {
            *sum = sum.wrapping_add(o.rest * i32::from(xs[byte % GROUP]));
        }
    }
}

fn portable(a: &Columns, w: &PackedWeights, channels: Range<usize>, count: usize, out: &mut [i32]) {
    let k_pad = w.row_len();
    for (co, sums) in channels.zip(out.chunks_exact_mut(count)) {
        sums.fill(0);
        let weights = &w.rows[co * k_pad..(co + 1) * k_pad];
        for (kc, &off) in a.koffs.iter().enumerate() {
            for (g, ws) in weights[kc * CHUNK..(kc + 1) * CHUNK]
                .chunks_exact(GROUP)
                .enumerate()
            {
                let group = &a.base[off + g * a.group_stride..][..count * GROUP];
                for (sum, xs) in sums.iter_mut().zip(group.chunks_exact(GROUP)) {
                    let dot: i32 = xs
                        .iter()
                        .zip(ws)
                        .map(|(&x, &w)| i32::from(x) * i32::from(w))
                        .sum();
                    *sum = sum.wrapping_add(dot);
                }
            }
        }
    }
}

/// Intel AMX (Sapphire Rapids and later): `tdpbsud` multiplies a 16 × 64 `i8` tile by a
/// 64 × 16 `u8` tile into 16 × 16 `i32` in one instruction, ~10× the VNNI rate. Rust has no
/// stable AMX intrinsics, hence `asm!`; Linux hands out the tile state only on request.
#[cfg(target_arch = "x86_64")]
mod amx {
    use crate::infer::tract_ops::quant_conv::gemm::{Columns, PackedWeights, BLOCK, CHUNK, GROUP, TILE};
    use std::arch::asm;
    use std::ops::Range;

    pub use crate::infer::cpu::amx_int8 as available;

    /// Palette 1, all eight tiles 16 rows × 64 bytes.
    #[repr(C, align(64))]
    struct TileConfig([u8; 64]);

    /// # Safety
    /// AMX must be [`available`]; `count` a multiple of [`BLOCK`], `channels` whole blocks of
    /// it inside `w`; every chunk's pixels inside `a.base`; `out` at least `count *
    /// channels.len()` long.
    pub unsafe fn multiply(
        a: &Columns,
        w: &PackedWeights,
        channels: Range<usize>,
        count: usize,
        out: &mut [i32],
    ) {
        let mut config = TileConfig([0; 64]);
        config.0[0] = 1;
        for t in 0..8 {
            config.0[16 + 2 * t] = CHUNK as u8;
            config.0[48 + t] = TILE as u8;
        }
        let row_len = w.row_len();
        let out_stride = count * 4;
        unsafe {
            asm!("ldtilecfg [{}]", in(reg) config.0.as_ptr(), options(nostack, readonly));
            for n0 in channels.clone().step_by(BLOCK) {
                let w0 = w.rows.as_ptr().add(n0 * row_len);
                let w1 = w0.add(TILE * row_len);
                for q0 in (0..count).step_by(BLOCK) {
                    let pixels = a.base.as_ptr().add(q0 * GROUP);
                    asm!(
                        "tilezero tmm0",
                        "tilezero tmm1",
                        "tilezero tmm2",
                        "tilezero tmm3",
                        options(nostack, nomem)
                    );
                    for (kc, &off) in a.koffs.iter().enumerate() {
                        let x0 = pixels.add(off);
                        // tdpbsud: signed weights (rows) × unsigned activations (VNNI columns).
                        asm!(
                            "tileloadd tmm4, [{w0} + {ws}*1]",
                            "tileloadd tmm5, [{w1} + {ws}*1]",
                            "tileloadd tmm6, [{x0} + {xs}*1]",
                            "tileloadd tmm7, [{x1} + {xs}*1]",
                            "tdpbsud tmm0, tmm4, tmm6",
                            "tdpbsud tmm1, tmm4, tmm7",
                            "tdpbsud tmm2, tmm5, tmm6",
                            "tdpbsud tmm3, tmm5, tmm7",
                            w0 = in(reg) w0.add(kc * CHUNK),
                            w1 = in(reg) w1.add(kc * CHUNK),
                            x0 = in(reg) x0,
                            x1 = in(reg) x0.add(TILE * GROUP),
                            ws = in(reg) row_len,
                            xs = in(reg) a.group_stride,
                            options(nostack, readonly),
                        );
                    }
                    let o = out.as_mut_ptr().add((n0 - channels.start) * count + q0);
                    asm!(
                        "tilestored [{o0} + {s}*1], tmm0",
                        "tilestored [{o1} + {s}*1], tmm1",
                        "tilestored [{o2} + {s}*1], tmm2",
                        "tilestored [{o3} + {s}*1], tmm3",
                        o0 = in(reg) o,
                        o1 = in(reg) o.add(TILE),
                        o2 = in(reg) o.add(TILE * count),
                        o3 = in(reg) o.add(TILE * count + TILE),
                        s = in(reg) out_stride,
                        options(nostack),
                    );
                }
            }
            asm!("tilerelease", options(nostack, nomem));
        }
    }
}

/// Pixels the SIMD kernels take at a time, every channel block over them, so that their
/// activations stay in L2.
#[cfg(target_arch = "x86_64")]
const PIXELS_IN_L2: usize = 128;

/// Calls `block(co, q0)` for every block of `rows` channels × `pixels` pixels:
/// [`PIXELS_IN_L2`] pixels at a time, every channel block over them.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn for_blocks(
    channels: Range<usize>,
    rows: usize,
    count: usize,
    pixels: usize,
    mut block: impl FnMut(usize, usize),
) {
    for t0 in (0..count).step_by(PIXELS_IN_L2) {
        let t1 = (t0 + PIXELS_IN_L2).min(count);
        for co in channels.clone().step_by(rows) {
            for q0 in (t0..t1).step_by(pixels) {
                block(co, q0);
            }
        }
    }
}

/// AVX-512 VNNI (Intel Ice Lake and later, AMD Zen 4 and later): `vpdpbusd` multiplies
/// sixteen pixels' four activation bytes (`u8`, the VNNI order as it lies) by one channel's
/// four weights (`i8`, broadcast) and adds each pixel's four products into its `i32` lane,
/// exactly. A block is eight output channels × 32 pixels in sixteen accumulators: per group
/// two activation loads and eight weight broadcasts feed sixteen products.
#[cfg(target_arch = "x86_64")]
mod vnni {
    use crate::infer::tract_ops::quant_conv::gemm::{for_blocks, Columns, PackedWeights, CHUNK, GROUP};
    use std::arch::asm;
    use std::arch::x86_64::*;
    use std::ops::Range;

    /// Output channels one block covers (the `asm!` names them).
    pub const ROWS: usize = 8;
    /// Pixels one block covers: two registers of sixteen.
    const PIXELS: usize = 32;

    pub fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512vnni")
    }

    /// # Safety
    /// AVX-512 VNNI must be [`available`]; `count` a multiple of [`PIXELS`], `channels` whole
    /// blocks of [`ROWS`] inside `w`; `w.rows` packed; every chunk's pixels inside `a.base`;
    /// `out` at least `count * channels.len()`.
    #[target_feature(enable = "avx512f,avx512vnni")]
    pub unsafe fn multiply(
        a: &Columns,
        w: &PackedWeights,
        channels: Range<usize>,
        count: usize,
        out: &mut [i32],
    ) {
        let row_len = w.row_len();
        for_blocks(channels.clone(), ROWS, count, PIXELS, |co, q0| {
            // Safety (all below): reads of `w.rows`' rows `co..co + ROWS` and of each chunk's
            // 128 bytes at pixel `q0`, stores of 32 sums at `q0` of those rows: inside, by the
            // caller's promise.
            unsafe {
                let weights = w.rows.as_ptr().add(co * row_len);
                let mut acc = [_mm512_setzero_si512(); 2 * ROWS];
                for (kc, &off) in a.koffs.iter().enumerate() {
                    let [a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15] = &mut acc;
                    // `asm!` as in the AVX2 kernels (no bounds checks in the loads).
                    asm!(
                        "2:",
                        "vmovdqu32 {x0}, [{px}]",
                        "vmovdqu32 {x1}, [{px} + 64]",
                        "vpbroadcastd {w}, [{pw}]",
                        "vpdpbusd {a0}, {x0}, {w}",
                        "vpdpbusd {a1}, {x1}, {w}",
                        "vpbroadcastd {w}, [{pw} + {rs}]",
                        "vpdpbusd {a2}, {x0}, {w}",
                        "vpdpbusd {a3}, {x1}, {w}",
                        "vpbroadcastd {w}, [{pw} + {rs} * 2]",
                        "vpdpbusd {a4}, {x0}, {w}",
                        "vpdpbusd {a5}, {x1}, {w}",
                        "vpbroadcastd {w}, [{pw} + {rs3}]",
                        "vpdpbusd {a6}, {x0}, {w}",
                        "vpdpbusd {a7}, {x1}, {w}",
                        "vpbroadcastd {w}, [{pw4}]",
                        "vpdpbusd {a8}, {x0}, {w}",
                        "vpdpbusd {a9}, {x1}, {w}",
                        "vpbroadcastd {w}, [{pw4} + {rs}]",
                        "vpdpbusd {a10}, {x0}, {w}",
                        "vpdpbusd {a11}, {x1}, {w}",
                        "vpbroadcastd {w}, [{pw4} + {rs} * 2]",
                        "vpdpbusd {a12}, {x0}, {w}",
                        "vpdpbusd {a13}, {x1}, {w}",
                        "vpbroadcastd {w}, [{pw4} + {rs3}]",
                        "vpdpbusd {a14}, {x0}, {w}",
                        "vpdpbusd {a15}, {x1}, {w}",
                        "add {px}, {gs}",
                        "add {pw}, 4",
                        "add {pw4}, 4",
                        "dec {n}",
                        "jnz 2b",
                        px = inout(reg) a.base.as_ptr().add(off + q0 * GROUP) => _,
                        pw = inout(reg) weights.add(kc * CHUNK) => _,
                        pw4 = inout(reg) weights.add(4 * row_len + kc * CHUNK) => _,
                        n = inout(reg) CHUNK / GROUP => _,
                        rs = in(reg) row_len,
                        rs3 = in(reg) 3 * row_len,
                        gs = in(reg) a.group_stride,
                        x0 = out(zmm_reg) _,
                        x1 = out(zmm_reg) _,
                        w = out(zmm_reg) _,
                        a0 = inout(zmm_reg) *a0,
                        a1 = inout(zmm_reg) *a1,
                        a2 = inout(zmm_reg) *a2,
                        a3 = inout(zmm_reg) *a3,
                        a4 = inout(zmm_reg) *a4,
                        a5 = inout(zmm_reg) *a5,
                        a6 = inout(zmm_reg) *a6,
                        a7 = inout(zmm_reg) *a7,
                        a8 = inout(zmm_reg) *a8,
                        a9 = inout(zmm_reg) *a9,
                        a10 = inout(zmm_reg) *a10,
                        a11 = inout(zmm_reg) *a11,
                        a12 = inout(zmm_reg) *a12,
                        a13 = inout(zmm_reg) *a13,
                        a14 = inout(zmm_reg) *a14,
                        a15 = inout(zmm_reg) *a15,
                        options(nostack, readonly),
                    );
                }
                for (r, halves) in acc.chunks_exact(2).enumerate() {
                    let o = out.as_mut_ptr().add((co - channels.start + r) * count + q0);
                    _mm512_storeu_si512(o.cast(), halves[0]);
                    _mm512_storeu_si512(o.add(16).cast(), halves[1]);
                }
            }
        });
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod vnni {
    use crate::infer::tract_ops::quant_conv::gemm::{Columns, PackedWeights};
    use std::ops::Range;

    pub const ROWS: usize = 8;

    pub fn available() -> bool {
        false
    }

    pub unsafe fn multiply(_: &Columns, _: &PackedWeights, _: Range<usize>, _: usize, _: &mut [i32]) {
        unreachable!("AVX-512 VNNI is x86-64 only and never reported available here")
    }
}

/// AVX2 without VNNI (AMD Zen 2/3, Intel before Ice Lake), two kernels. `vpmaddwd` multiplies
/// sixteen 16-bit pairs into eight exact `i32` sums, for any weights: a block is four output
/// channels × eight pixels in eight accumulators. `vpmaddubsw` multiplies 32 `u8 × i8` pairs
/// into sixteen 16-bit sums, which saturate unless the weights lie within [`NARROW_REACH`] of
/// their centre (the few that do not are clamped, their rest added apart by `add_outliers`);
/// `vpmaddwd` by ones then adds those pairs into eight `i32` — the narrow kernel,
/// four channels × sixteen pixels a block, ~1.6× the other's products a second on Zen 3. Pixels
/// are taken 128 at a time so that their activations stay in L2 while every channel passes.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use crate::infer::tract_ops::quant_conv::gemm::{for_blocks, Columns, PackedWeights, CHUNK, GROUP};
    use std::arch::asm;
    use std::arch::x86_64::*;
    use std::ops::Range;

    /// Output channels one block covers (the `asm!` names them).
    pub const ROWS: usize = 4;
    const PIXELS: usize = 8;

    pub fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }

    /// # Safety
    /// AVX2 must be [`available`]; `count` a multiple of [`PIXELS`], `channels` whole blocks
    /// of [`ROWS`] inside `w`; `w.wide` packed; every chunk's pixels inside `a.base`; `out` at
    /// least `count * channels.len()`.
    #[target_feature(enable = "avx2")]
    pub unsafe fn multiply(
        a: &Columns,
        w: &PackedWeights,
        channels: Range<usize>,
        count: usize,
        out: &mut [i32],
    ) {
        let row_len = w.row_len();
        for_blocks(channels.clone(), ROWS, count, PIXELS, |co, q0| {
            // Safety (all below): reads of `w.wide`'s rows `co..co + ROWS` and of each
            // chunk's 32 bytes at pixel `q0`, stores of eight sums at `q0` of those rows:
            // inside, by the caller's promise.
            unsafe {
                let weights = w.wide.as_ptr().add(co * row_len);
                {
                    let mut acc = [_mm256_setzero_si256(); 2 * ROWS];
                    for (kc, &off) in a.koffs.iter().enumerate() {
                        let [a0, a1, a2, a3, a4, a5, a6, a7] = &mut acc;
                        // `asm!` rather than intrinsics: our crate's debug assertions put a
                        // bounds check in each intrinsic load (the loop ran at half speed).
                        // A group: four pixels' four patch bytes each as 16-bit lanes, twice;
                        // each channel's four weights broadcast; the pairs' sums added.
                        asm!(
                            "2:",
                            "vpmovzxbw {x0}, [{px}]",
                            "vpmovzxbw {x1}, [{px} + 16]",
                            "vpbroadcastq {w}, [{pw}]",
                            "vpmaddwd {t}, {x0}, {w}",
                            "vpaddd {a0}, {a0}, {t}",
                            "vpmaddwd {t}, {x1}, {w}",
                            "vpaddd {a1}, {a1}, {t}",
                            "vpbroadcastq {w}, [{pw} + {rs}]",
                            "vpmaddwd {t}, {x0}, {w}",
                            "vpaddd {a2}, {a2}, {t}",
                            "vpmaddwd {t}, {x1}, {w}",
                            "vpaddd {a3}, {a3}, {t}",
                            "vpbroadcastq {w}, [{pw} + {rs} * 2]",
                            "vpmaddwd {t}, {x0}, {w}",
                            "vpaddd {a4}, {a4}, {t}",
                            "vpmaddwd {t}, {x1}, {w}",
                            "vpaddd {a5}, {a5}, {t}",
                            "vpbroadcastq {w}, [{pw} + {rs3}]",
                            "vpmaddwd {t}, {x0}, {w}",
                            "vpaddd {a6}, {a6}, {t}",
                            "vpmaddwd {t}, {x1}, {w}",
                            "vpaddd {a7}, {a7}, {t}",
                            "add {px}, {gs}",
                            "add {pw}, 8",
                            "dec {n}",
                            "jnz 2b",
                            px = inout(reg) a.base.as_ptr().add(off + q0 * GROUP) => _,
                            pw = inout(reg) weights.add(kc * CHUNK) => _,
                            n = inout(reg) CHUNK / GROUP => _,
                            rs = in(reg) 2 * row_len,
                            rs3 = in(reg) 6 * row_len,
                            gs = in(reg) a.group_stride,
                            x0 = out(ymm_reg) _,
                            x1 = out(ymm_reg) _,
                            w = out(ymm_reg) _,
                            t = out(ymm_reg) _,
                            a0 = inout(ymm_reg) *a0,
                            a1 = inout(ymm_reg) *a1,
                            a2 = inout(ymm_reg) *a2,
                            a3 = inout(ymm_reg) *a3,
                            a4 = inout(ymm_reg) *a4,
                            a5 = inout(ymm_reg) *a5,
                            a6 = inout(ymm_reg) *a6,
                            a7 = inout(ymm_reg) *a7,
                            options(nostack, readonly),
                        );
                    }
                    for (r, acc) in acc.chunks_exact(2).enumerate() {
                        // Each pixel's two half sums side by side: added, back in order.
                        let sums =
                            _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_hadd_epi32(acc[0], acc[1]));
                        _mm256_storeu_si256(
                            out.as_mut_ptr()
                                .add((co - channels.start + r) * count + q0)
                                .cast(),
                            sums,
                        );
                    }
                }
            }
        });
    }

    /// As [`multiply`], for weights packed narrow (`w.rows`, clamped to [`NARROW_REACH`]).
    ///
    /// # Safety
    /// As [`multiply`], with `w.rows` packed instead of `w.wide`.
    #[target_feature(enable = "avx2")]
    pub unsafe fn multiply_narrow(
        a: &Columns,
        w: &PackedWeights,
        channels: Range<usize>,
        count: usize,
        out: &mut [i32],
    ) {
        const NARROW_PIXELS: usize = 16;
        let row_len = w.row_len();
        let ones = _mm256_set1_epi16(1);
        for_blocks(channels.clone(), ROWS, count, NARROW_PIXELS, |co, q0| {
            // Safety (all below): reads of `w.rows`' rows `co..co + ROWS` and of each
            // chunk's 64 bytes at pixel `q0`, stores of sixteen sums at `q0` of those rows:
            // inside, by the caller's promise.
            unsafe {
                let weights = w.rows.as_ptr().add(co * row_len);
                {
                    let mut acc = [_mm256_setzero_si256(); 2 * ROWS];
                    for (kc, &off) in a.koffs.iter().enumerate() {
                        let [a0, a1, a2, a3, a4, a5, a6, a7] = &mut acc;
                        // A group: sixteen pixels' four patch bytes, as two rows of eight;
                        // each channel's four weights broadcast; the byte pairs' 16-bit
                        // sums, then those pairs' sums in 32 bits, added per pixel.
                        asm!(
                            "2:",
                            "vmovdqu {x0}, [{px}]",
                            "vmovdqu {x1}, [{px} + 32]",
                            "vpbroadcastd {w}, [{pw}]",
                            "vpmaddubsw {t}, {x0}, {w}",
                            "vpmaddwd {t}, {t}, {ones}",
                            "vpaddd {a0}, {a0}, {t}",
                            "vpmaddubsw {t}, {x1}, {w}",
                            "vpmaddwd {t}, {t}, {ones}",
                            "vpaddd {a1}, {a1}, {t}",
                            "vpbroadcastd {w}, [{pw} + {rs}]",
                            "vpmaddubsw {t}, {x0}, {w}",
                            "vpmaddwd {t}, {t}, {ones}",
                            "vpaddd {a2}, {a2}, {t}",
                            "vpmaddubsw {t}, {x1}, {w}",
                            "vpmaddwd {t}, {t}, {ones}",
                            "vpaddd {a3}, {a3}, {t}",
                            "vpbroadcastd {w}, [{pw} + {rs} * 2]",
                            "vpmaddubsw {t}, {x0}, {w}",
                            "vpmaddwd {t}, {t}, {ones}",
                            "vpaddd {a4}, {a4}, {t}",
                            "vpmaddubsw {t}, {x1}, {w}",
                            "vpmaddwd {t}, {t}, {ones}",
                            "vpaddd {a5}, {a5}, {t}",
                            "vpbroadcastd {w}, [{pw} + {rs3}]",
                            "vpmaddubsw {t}, {x0}, {w}",
                            "vpmaddwd {t}, {t}, {ones}",
                            "vpaddd {a6}, {a6}, {t}",
                            "vpmaddubsw {t}, {x1}, {w}",
                            "vpmaddwd {t}, {t}, {ones}",
                            "vpaddd {a7}, {a7}, {t}",
                            "add {px}, {gs}",
                            "add {pw}, 4",
                            "dec {n}",
                            "jnz 2b",
                            px = inout(reg) a.base.as_ptr().add(off + q0 * GROUP) => _,
                            pw = inout(reg) weights.add(kc * CHUNK) => _,
                            n = inout(reg) CHUNK / GROUP => _,
                            rs = in(reg) row_len,
                            rs3 = in(reg) 3 * row_len,
                            gs = in(reg) a.group_stride,
                            ones = in(ymm_reg) ones,
                            x0 = out(ymm_reg) _,
                            x1 = out(ymm_reg) _,
                            w = out(ymm_reg) _,
                            t = out(ymm_reg) _,
                            a0 = inout(ymm_reg) *a0,
                            a1 = inout(ymm_reg) *a1,
                            a2 = inout(ymm_reg) *a2,
                            a3 = inout(ymm_reg) *a3,
                            a4 = inout(ymm_reg) *a4,
                            a5 = inout(ymm_reg) *a5,
                            a6 = inout(ymm_reg) *a6,
                            a7 = inout(ymm_reg) *a7,
                            options(nostack, readonly),
                        );
                    }
                    for (r, halves) in acc.chunks_exact(2).enumerate() {
                        let o = out.as_mut_ptr().add((co - channels.start + r) * count + q0);
                        _mm256_storeu_si256(o.cast(), halves[0]);
                        _mm256_storeu_si256(o.add(PIXELS).cast(), halves[1]);
                    }
                }
            }
        });
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod avx2 {
    use crate::infer::tract_ops::quant_conv::gemm::{Columns, PackedWeights};
    use std::ops::Range;

    pub const ROWS: usize = 4;

    pub fn available() -> bool {
        false
    }

    pub unsafe fn multiply(_: &Columns, _: &PackedWeights, _: Range<usize>, _: usize, _: &mut [i32]) {
        unreachable!("AVX2 is x86-64 only and never reported available here")
    }

    pub unsafe fn multiply_narrow(_: &Columns, _: &PackedWeights, _: Range<usize>, _: usize, _: &mut [i32]) {
        unreachable!("AVX2 is x86-64 only and never reported available here")
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod amx {
    pub use crate::infer::cpu::amx_int8 as available;
    use crate::infer::tract_ops::quant_conv::gemm::{Columns, PackedWeights};
    use std::ops::Range;

    pub unsafe fn multiply(_: &Columns, _: &PackedWeights, _: Range<usize>, _: usize, _: &mut [i32]) {
        unreachable!("AMX is x86-64 only and never reported available here")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random activations and weights, full range, 7-bit and a bell with outliers (the
    /// extremes of reach where activations are 255): every kernel gives the plain sums, on a
    /// group stride that is not the pixel count and chunk offsets out of order.
    #[test]
    fn kernels_give_the_plain_sums() {
        let mut rng = crate::rng::SplitMix64::new(3);
        // 160 pixels: AVX2's pixels in L2 end one block and a part.
        let (count, c_out, chunks, group_stride) = (160, 64, 3, 300);
        let koffs = [2 * 16 * group_stride, 0, 16 * group_stride + 8];
        let mut base: Vec<u8> = (0..3 * 16 * group_stride + count * GROUP)
            .map(|_| rng.below(256) as u8)
            .collect();
        // Pixel 5's first two patch bytes of every group at the top.
        for &off in &koffs {
            for g in 0..CHUNK / GROUP {
                let at = off + g * group_stride + 5 * GROUP;
                base[at..at + 2].fill(255);
            }
        }
        let k_len = chunks * CHUNK - 5;
        let a = Columns {
            base: &base,
            group_stride,
            koffs: &koffs,
        };
        let at = |k: usize, q: usize| {
            base[koffs[k / CHUNK] + (k % CHUNK / GROUP) * group_stride + q * GROUP + k % GROUP]
        };
        let full: Vec<u8> = (0..c_out * chunks * CHUNK)
            .map(|_| rng.below(256) as u8)
            .collect();
        // 7-bit weights as `reduce_range` writes them, 0 and 127 side by side in each row.
        let mut seven_bit: Vec<u8> = (0..c_out * chunks * CHUNK)
            .map(|_| rng.below(128) as u8)
            .collect();
        for row in seven_bit.chunks_exact_mut(chunks * CHUNK) {
            row[..4].copy_from_slice(&[127, 127, 0, 0]);
        }
        // A trained layer's bell: nearly all within reach, a few far out (0 and 255, every
        // other row: one weight in 190), to be added apart.
        let mut bell: Vec<u8> = (0..c_out * chunks * CHUNK)
            .map(|_| 70 + rng.below(120) as u8)
            .collect();
        for row in bell.chunks_exact_mut(chunks * CHUNK).step_by(2) {
            row[..2].copy_from_slice(&[255, 0]);
        }
        let narrow = avx2::available();
        for (raw, narrow_here) in [(&full, false), (&seven_bit, narrow), (&bell, narrow)] {
            for kernel in Kernel::here() {
                let w = PackedWeights::new(c_out, k_len, kernel, |co, k| raw[co * chunks * CHUNK + k]);
                if kernel == Kernel::Avx2 {
                    let expected = if narrow_here {
                        Kernel::Avx2Narrow
                    } else {
                        Kernel::Avx2
                    };
                    assert_eq!(w.kernel, expected);
                }
                let expected: Vec<i32> = (0..c_out * count)
                    .map(|i| {
                        let (co, q) = (i / count, i % count);
                        (0..k_len)
                            .map(|k| {
                                i32::from(at(k, q)) * (i32::from(raw[co * chunks * CHUNK + k]) - w.centre)
                            })
                            .sum()
                    })
                    .collect();
                let mut out = vec![0; count * c_out];
                multiply(&a, &w, 0..c_out, count, &mut out).unwrap();
                assert_eq!(out, expected, "{:?}", w.kernel);
                // Two channel ranges, as two threads take them.
                let half = c_out / 2;
                let (first, second) = out.split_at_mut(half * count);
                first.fill(0);
                second.fill(0);
                multiply(&a, &w, 0..half, count, first).unwrap();
                multiply(&a, &w, half..c_out, count, second).unwrap();
                assert_eq!(out, expected, "{:?} in halves", w.kernel);
            }
        }
    }

    #[test]
    fn pixels_past_the_buffer_are_refused() {
        let base = vec![0u8; 1000];
        let w = PackedWeights::new(32, 64, Kernel::Portable, |_, _| 0);
        let a = Columns {
            base: &base,
            group_stride: 60,
            koffs: &[0],
        };
        let mut out = vec![0; 32 * 32];
        // The last group row starts at 15 · 60 = 900: 25 pixels of 4 bytes fit, 26 do not.
        assert!(multiply(&a, &w, 0..32, 26, &mut out).is_err());
        assert!(multiply(&a, &w, 0..32, 25, &mut out).is_ok());
        let a = Columns {
            base: &base,
            group_stride: 60,
            koffs: &[0, 64],
        };
        assert!(multiply(&a, &w, 0..32, 1, &mut out).is_err(), "chunk count");
        let a = Columns {
            base: &base,
            group_stride: 60,
            koffs: &[0],
        };
        assert!(
            multiply(&a, &w, 16..33, 1, &mut out).is_err(),
            "channels past the weights"
        );
    }
}
