//! The integer matrix product at the heart of [`super::QuantConv`]: `u8` activation rows times
//! `i8` weights into `i32`, on Intel AMX tiles where the CPU has them, else a portable loop
//! (same sums, exact in both).
//!
//! The activation matrix is never built for a stride-1 convolution: row `q` of chunk `kc` (64
//! bytes of the patch) starts at `rows.base[q * row_stride + koffs[kc]]`, which for a padded
//! channels-last image is one input pixel's 64 channels of one tap.

/// Bytes of the patch in one tile row, and rows (or columns) in one tile.
pub const CHUNK: usize = 64;
const TILE: usize = 16;
/// Output rows and channels one AMX block covers (2 × 2 tiles).
pub const BLOCK: usize = 2 * TILE;

/// Where each activation row's patch lies.
pub struct Rows<'a> {
    pub base: &'a [u8],
    pub row_stride: usize,
    /// Offset of each 64-byte chunk of the patch from the row's start.
    pub koffs: &'a [usize],
}

impl Rows<'_> {
    /// Whether `rows` rows of every chunk lie inside `base`.
    fn fits(&self, rows: usize) -> bool {
        let last = self.koffs.iter().max().copied().unwrap_or(0);
        rows == 0 || (rows - 1) * self.row_stride + last + CHUNK <= self.base.len()
    }
}

/// Weights as the kernels read them: `w - 128` as `i8` (exact for `u8` weights), `k` padded to
/// whole chunks with zeros, twice: in AMX tile order and one row per output channel.
pub struct PackedWeights {
    pub c_out: usize,
    pub chunks: usize,
    /// Tile `(n / 16, kc)`: 16 rows (4 patch bytes each) × 16 channels × 4 bytes.
    tiles: Vec<i8>,
    /// `[c_out][chunks * 64]`.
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
        let n_tiles = c_out.div_ceil(TILE);
        let mut tiles = vec![0i8; n_tiles * chunks * TILE * CHUNK];
        for co in 0..c_out {
            for k in 0..k_pad {
                let tile = (co / TILE) * chunks + k / CHUNK;
                let (group, byte) = ((k % CHUNK) / 4, k % 4);
                tiles[tile * TILE * CHUNK + group * CHUNK + (co % TILE) * 4 + byte] = rows[co * k_pad + k];
            }
        }
        Self {
            c_out,
            chunks,
            tiles,
            rows,
        }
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

/// `out[q * c_out + co] = Σ_k a(q, k) · w(co, k)` for `q < rows_count` (a multiple of
/// [`BLOCK`] for AMX, which also wants `c_out` a multiple of it).
pub fn multiply(
    kernel: Kernel,
    a: &Rows,
    w: &PackedWeights,
    rows_count: usize,
    out: &mut [i32],
) -> Result<(), String> {
    if a.koffs.len() != w.chunks {
        return Err(format!(
            "{} chunks of activations for {} of weights",
            a.koffs.len(),
            w.chunks
        ));
    }
    if !a.fits(rows_count) || out.len() < rows_count * w.c_out {
        return Err(format!("{rows_count} rows do not fit the buffers"));
    }
    match kernel {
        Kernel::Amx => {
            if !rows_count.is_multiple_of(BLOCK) || !w.c_out.is_multiple_of(BLOCK) || !amx::available() {
                return Err(format!(
                    "AMX cannot take {rows_count} rows × {} channels here",
                    w.c_out
                ));
            }
            // Safety: AMX is available and permitted (checked above), every tile load lies
            // inside `a.base` (`fits`) and `w.tiles`, every store inside `out`.
            unsafe { amx::multiply(a, w, rows_count, out) };
        }
        Kernel::Portable => portable(a, w, rows_count, out),
    }
    Ok(())
}

fn portable(a: &Rows, w: &PackedWeights, rows_count: usize, out: &mut [i32]) {
    let k_pad = w.chunks * CHUNK;
    for q in 0..rows_count {
        let row = q * a.row_stride;
        for co in 0..w.c_out {
            let weights = &w.rows[co * k_pad..(co + 1) * k_pad];
            let mut sum = 0i32;
            for (kc, &off) in a.koffs.iter().enumerate() {
                let acts = &a.base[row + off..row + off + CHUNK];
                let ws = &weights[kc * CHUNK..(kc + 1) * CHUNK];
                sum += acts
                    .iter()
                    .zip(ws)
                    .map(|(&x, &w)| i32::from(x) * i32::from(w))
                    .sum::<i32>();
            }
            out[q * w.c_out + co] = sum;
        }
    }
}

/// Intel AMX (Sapphire Rapids and later): `tdpbusd` multiplies a 16 × 64 `u8` tile by a
/// 64 × 16 `i8` tile into 16 × 16 `i32` in one instruction, ~10× the VNNI rate. Rust has no
/// stable AMX intrinsics, hence `asm!`; Linux hands out the tile state only on request.
#[cfg(target_arch = "x86_64")]
mod amx {
    use super::{PackedWeights, Rows, BLOCK, CHUNK, TILE};
    use std::arch::asm;

    pub use crate::infer::cpu::amx_int8 as available;

    /// Palette 1, all eight tiles 16 rows × 64 bytes.
    #[repr(C, align(64))]
    struct TileConfig([u8; 64]);

    /// # Safety
    /// AMX must be [`available`]; `rows_count` and `w.c_out` multiples of [`BLOCK`]; every row
    /// of every chunk inside `a.base`; `out` at least `rows_count * w.c_out` long.
    pub unsafe fn multiply(a: &Rows, w: &PackedWeights, rows_count: usize, out: &mut [i32]) {
        let mut config = TileConfig([0; 64]);
        config.0[0] = 1;
        for t in 0..8 {
            config.0[16 + 2 * t] = CHUNK as u8;
            config.0[48 + t] = TILE as u8;
        }
        let tile_bytes = TILE * CHUNK;
        let out_stride = w.c_out * 4;
        unsafe {
            asm!("ldtilecfg [{}]", in(reg) config.0.as_ptr(), options(nostack, readonly));
            for q0 in (0..rows_count).step_by(BLOCK) {
                let row0 = a.base.as_ptr().add(q0 * a.row_stride);
                let row1 = row0.add(TILE * a.row_stride);
                for n0 in (0..w.c_out).step_by(BLOCK) {
                    let b0 = w.tiles.as_ptr().add((n0 / TILE) * w.chunks * tile_bytes);
                    let b1 = b0.add(w.chunks * tile_bytes);
                    asm!(
                        "tilezero tmm0",
                        "tilezero tmm1",
                        "tilezero tmm2",
                        "tilezero tmm3",
                        options(nostack, nomem)
                    );
                    for (kc, &off) in a.koffs.iter().enumerate() {
                        asm!(
                            "tileloadd tmm4, [{a0} + {s}*1]",
                            "tileloadd tmm5, [{a1} + {s}*1]",
                            "tileloadd tmm6, [{b0} + {bs}*1]",
                            "tileloadd tmm7, [{b1} + {bs}*1]",
                            "tdpbusd tmm0, tmm4, tmm6",
                            "tdpbusd tmm1, tmm4, tmm7",
                            "tdpbusd tmm2, tmm5, tmm6",
                            "tdpbusd tmm3, tmm5, tmm7",
                            a0 = in(reg) row0.add(off),
                            a1 = in(reg) row1.add(off),
                            b0 = in(reg) b0.add(kc * tile_bytes),
                            b1 = in(reg) b1.add(kc * tile_bytes),
                            s = in(reg) a.row_stride,
                            bs = in(reg) CHUNK,
                            options(nostack, readonly),
                        );
                    }
                    let o = out.as_mut_ptr().add(q0 * w.c_out + n0);
                    asm!(
                        "tilestored [{o0} + {s}*1], tmm0",
                        "tilestored [{o1} + {s}*1], tmm1",
                        "tilestored [{o2} + {s}*1], tmm2",
                        "tilestored [{o3} + {s}*1], tmm3",
                        o0 = in(reg) o,
                        o1 = in(reg) o.add(TILE),
                        o2 = in(reg) o.add(TILE * w.c_out),
                        o3 = in(reg) o.add(TILE * w.c_out + TILE),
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
    use super::{PackedWeights, Rows};
    pub use crate::infer::cpu::amx_int8 as available;

    pub unsafe fn multiply(_: &Rows, _: &PackedWeights, _: usize, _: &mut [i32]) {
        unreachable!("AMX is x86-64 only and never reported available here")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random rows and weights: every kernel gives the plain sums, on a stride that is not the
    /// patch length and chunk offsets out of order.
    #[test]
    fn kernels_give_the_plain_sums() {
        let mut rng = crate::rng::SplitMix64::new(3);
        let (rows_count, c_out, chunks, stride) = (64, 64, 3, 200);
        let koffs = [128usize, 0, 64];
        let base: Vec<u8> = (0..rows_count * stride + 200)
            .map(|_| rng.below(256) as u8)
            .collect();
        let raw: Vec<u8> = (0..c_out * chunks * CHUNK)
            .map(|_| rng.below(256) as u8)
            .collect();
        let k_len = chunks * CHUNK - 5;
        let w = PackedWeights::new(c_out, k_len, |co, k| raw[co * chunks * CHUNK + k]);
        let a = Rows {
            base: &base,
            row_stride: stride,
            koffs: &koffs,
        };
        let expected: Vec<i32> = (0..rows_count * c_out)
            .map(|i| {
                let (q, co) = (i / c_out, i % c_out);
                (0..k_len)
                    .map(|k| {
                        let x = base[q * stride + koffs[k / CHUNK] + k % CHUNK];
                        i32::from(x) * (i32::from(raw[co * chunks * CHUNK + k]) - 128)
                    })
                    .sum()
            })
            .collect();
        let mut kernels = vec![Kernel::Portable];
        if Kernel::best() == Kernel::Amx {
            kernels.push(Kernel::Amx);
        }
        for kernel in kernels {
            let mut out = vec![0; rows_count * c_out];
            multiply(kernel, &a, &w, rows_count, &mut out).unwrap();
            assert_eq!(out, expected, "{kernel:?}");
        }
    }

    #[test]
    fn rows_past_the_buffer_are_refused() {
        let base = vec![0u8; 1000];
        let w = PackedWeights::new(32, 64, |_, _| 0);
        let a = Rows {
            base: &base,
            row_stride: 64,
            koffs: &[0],
        };
        let mut out = vec![0; 32 * 32];
        assert!(multiply(Kernel::Portable, &a, &w, 16, &mut out).is_err());
        assert!(multiply(Kernel::Portable, &a, &w, 15, &mut out).is_ok());
        let a = Rows {
            base: &base,
            row_stride: 64,
            koffs: &[0, 64],
        };
        assert!(
            multiply(Kernel::Portable, &a, &w, 1, &mut out).is_err(),
            "chunk count"
        );
    }
}
