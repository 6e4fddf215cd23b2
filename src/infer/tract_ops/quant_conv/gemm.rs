//! The integer matrix product at the heart of the fused convolution (`QuantConv`): `i8`
//! weights times `u8` activations into `i32`, one row per output channel and one column per
//! pixel, on Intel AMX tiles where the CPU has them, else a portable loop (the same exact sums).
//!
//! The activations are read in AMX's "VNNI" order, four patch bytes of a pixel together: patch
//! byte `k` of pixel `q` lies at `base[koffs[k / 64] + (k % 64 / 4) · group_stride + 4q + k % 4]`.
//! For a stride-1 convolution over an image stored as planes of four channels, that is the image
//! itself (no patch matrix is built); the output comes out channel by channel, as NCHW wants.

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

/// Weights as the kernels read them: `w - 128` as `i8` (exact for `u8` weights), one row of
/// `chunks * 64` patch bytes per output channel, padded with zeros.
pub struct PackedWeights {
    pub c_out: usize,
    pub chunks: usize,
    rows: Vec<i8>,
}

impl PackedWeights {
    /// `weight(co, k)` for `k < k_len` is the raw `u8` weight of channel `co` at patch byte `k`.
    pub fn new(c_out: usize, k_len: usize, weight: impl Fn(usize, usize) -> u8) -> Self {
        let chunks = k_len.div_ceil(CHUNK);
        let k_pad = chunks * CHUNK;
        let mut rows = vec![0i8; c_out * k_pad];
        for co in 0..c_out {
            for k in 0..k_len {
                rows[co * k_pad + k] = (i16::from(weight(co, k)) - 128) as i8;
            }
        }
        Self { c_out, chunks, rows }
    }

    fn row_len(&self) -> usize {
        self.chunks * CHUNK
    }
}

/// Which kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    Amx,
    Portable,
}

impl Kernel {
    /// AMX when this CPU and kernel allow it, else the portable loop.
    pub fn best() -> Self {
        if amx::available() {
            Kernel::Amx
        } else {
            Kernel::Portable
        }
    }
}

/// `out[co * count + q] = Σ_k w(co, k) · a(k, q)` for `q < count` (for AMX a multiple of
/// [`BLOCK`], as `c_out` must be).
pub fn multiply(
    kernel: Kernel,
    a: &Columns,
    w: &PackedWeights,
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
    if !a.fits(count) || out.len() < count * w.c_out {
        return Err(format!("{count} pixels do not fit the buffers"));
    }
    match kernel {
        Kernel::Amx => {
            if !count.is_multiple_of(BLOCK) || !w.c_out.is_multiple_of(BLOCK) || !amx::available() {
                return Err(format!(
                    "AMX cannot take {count} pixels × {} channels here",
                    w.c_out
                ));
            }
            // Safety: AMX is available and permitted (checked above), every tile load lies
            // inside `a.base` (`fits`) and `w.rows`, every store inside `out`.
            unsafe { amx::multiply(a, w, count, out) };
        }
        Kernel::Portable => portable(a, w, count, out),
    }
    Ok(())
}

fn portable(a: &Columns, w: &PackedWeights, count: usize, out: &mut [i32]) {
    let k_pad = w.row_len();
    for (co, sums) in out.chunks_exact_mut(count).enumerate().take(w.c_out) {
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

    pub use crate::infer::cpu::amx_int8 as available;

    /// Palette 1, all eight tiles 16 rows × 64 bytes.
    #[repr(C, align(64))]
    struct TileConfig([u8; 64]);

    /// # Safety
    /// AMX must be [`available`]; `count` and `w.c_out` multiples of [`BLOCK`]; every chunk's
    /// pixels inside `a.base`; `out` at least `count * w.c_out` long.
    pub unsafe fn multiply(a: &Columns, w: &PackedWeights, count: usize, out: &mut [i32]) {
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
            for n0 in (0..w.c_out).step_by(BLOCK) {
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
                    let o = out.as_mut_ptr().add(n0 * count + q0);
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

#[cfg(not(target_arch = "x86_64"))]
mod amx {
    pub use crate::infer::cpu::amx_int8 as available;
    use crate::infer::tract_ops::quant_conv::gemm::{Columns, PackedWeights};

    pub unsafe fn multiply(_: &Columns, _: &PackedWeights, _: usize, _: &mut [i32]) {
        unreachable!("AMX is x86-64 only and never reported available here")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random activations and weights: every kernel gives the plain sums, on a group stride
    /// that is not the pixel count and chunk offsets out of order.
    #[test]
    fn kernels_give_the_plain_sums() {
        let mut rng = crate::rng::SplitMix64::new(3);
        let (count, c_out, chunks, group_stride) = (64, 64, 3, 300);
        let koffs = [2 * 16 * group_stride, 0, 16 * group_stride + 8];
        let base: Vec<u8> = (0..3 * 16 * group_stride + 64)
            .map(|_| rng.below(256) as u8)
            .collect();
        let raw: Vec<u8> = (0..c_out * chunks * CHUNK)
            .map(|_| rng.below(256) as u8)
            .collect();
        let k_len = chunks * CHUNK - 5;
        let w = PackedWeights::new(c_out, k_len, |co, k| raw[co * chunks * CHUNK + k]);
        let a = Columns {
            base: &base,
            group_stride,
            koffs: &koffs,
        };
        let at = |k: usize, q: usize| {
            base[koffs[k / CHUNK] + (k % CHUNK / GROUP) * group_stride + q * GROUP + k % GROUP]
        };
        let expected: Vec<i32> = (0..c_out * count)
            .map(|i| {
                let (co, q) = (i / count, i % count);
                (0..k_len)
                    .map(|k| i32::from(at(k, q)) * (i32::from(raw[co * chunks * CHUNK + k]) - 128))
                    .sum()
            })
            .collect();
        let mut kernels = vec![Kernel::Portable];
        if Kernel::best() == Kernel::Amx {
            kernels.push(Kernel::Amx);
        }
        for kernel in kernels {
            let mut out = vec![0; count * c_out];
            multiply(kernel, &a, &w, count, &mut out).unwrap();
            assert_eq!(out, expected, "{kernel:?}");
        }
    }

    #[test]
    fn pixels_past_the_buffer_are_refused() {
        let base = vec![0u8; 1000];
        let w = PackedWeights::new(32, 64, |_, _| 0);
        let a = Columns {
            base: &base,
            group_stride: 60,
            koffs: &[0],
        };
        let mut out = vec![0; 32 * 32];
        // The last group row starts at 15 · 60 = 900: 25 pixels of 4 bytes fit, 26 do not.
        assert!(multiply(Kernel::Portable, &a, &w, 26, &mut out).is_err());
        assert!(multiply(Kernel::Portable, &a, &w, 25, &mut out).is_ok());
        let a = Columns {
            base: &base,
            group_stride: 60,
            koffs: &[0, 64],
        };
        assert!(
            multiply(Kernel::Portable, &a, &w, 1, &mut out).is_err(),
            "chunk count"
        );
    }
}
