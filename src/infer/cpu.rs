//! What this CPU offers the engines, asked once per process.

/// The CPU has Intel AMX with int8 products (AMX-TILE and AMX-INT8: Sapphire Rapids and later)
/// and Linux granted this process the tile state, which it hands out only on request.
pub fn amx_int8() -> bool {
    amx().int8
}

/// The CPU has AMX with bf16 products (AMX-TILE and AMX-BF16) and the tile state is granted.
pub fn amx_bf16() -> bool {
    amx().bf16
}

/// x86-64 whose only 8-bit dot product is AVX2's `vpmaddubsw` (no AVX-512 VNNI, no AVX-VNNI:
/// AMD Zen 1–3, Intel before Ice Lake). It adds two `u8 × i8` products in 16 bits and saturates,
/// so rten's `ConvInteger`, which uses it, is inexact there: ETH-XGaze's dynamic int8 came out
/// 9e13 off on a Zen 3 (tests/infer_parity.rs). Our fused convolution's AVX2 kernel is exact.
pub fn int8_dot_saturates() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        !std::arch::is_x86_feature_detected!("avx512vnni") && !std::arch::is_x86_feature_detected!("avxvnni")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[derive(Clone, Copy, Default)]
struct Amx {
    int8: bool,
    bf16: bool,
}

/// CPUID's AMX bits, the tile state asked for on the first call where there are tiles.
#[cfg(target_arch = "x86_64")]
fn amx() -> Amx {
    use std::sync::OnceLock;
    static AVAILABLE: OnceLock<Amx> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        let edx = std::arch::x86_64::__cpuid_count(7, 0).edx;
        let bit = |n: u32| edx & (1 << n) != 0;
        let (tile, bf16, int8) = (bit(24), bit(22), bit(25));
        if !tile {
            return Amx::default();
        }
        const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
        const XFEATURE_XTILEDATA: libc::c_long = 18;
        // Safety: a plain syscall with two integer arguments.
        let granted =
            unsafe { libc::syscall(libc::SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) } == 0;
        tracing::debug!(granted, int8, bf16, "AMX tile state requested");
        Amx {
            int8: granted && int8,
            bf16: granted && bf16,
        }
    })
}

/// AMX is x86-64 only.
#[cfg(not(target_arch = "x86_64"))]
fn amx() -> Amx {
    Amx::default()
}
