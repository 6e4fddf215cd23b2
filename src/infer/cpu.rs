//! What this CPU offers the engines, asked once per process.

/// The CPU has Intel AMX (AMX-TILE and AMX-INT8: Sapphire Rapids and later) and Linux granted
/// this process the tile state, which it hands out only on request. The first call asks.
#[cfg(target_arch = "x86_64")]
pub fn amx_int8() -> bool {
    use std::sync::OnceLock;
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        let leaf7 = std::arch::x86_64::__cpuid_count(7, 0);
        let (tile, int8) = (leaf7.edx & (1 << 24) != 0, leaf7.edx & (1 << 25) != 0);
        if !(tile && int8) {
            return false;
        }
        const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
        const XFEATURE_XTILEDATA: libc::c_long = 18;
        // Safety: a plain syscall with two integer arguments.
        let granted =
            unsafe { libc::syscall(libc::SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) } == 0;
        tracing::debug!(granted, "AMX tile state requested");
        granted
    })
}

/// AMX is x86-64 only.
#[cfg(not(target_arch = "x86_64"))]
pub fn amx_int8() -> bool {
    false
}
