//! The one dispatch to the AVX2 + FMA twins of the hot loops (the linear
//! solves' sums, the grey stage's normal equations, the set encoder's pooling):
//! detected once, then [`crate::simd_dispatch!`] calls the twin or the portable
//! body.

/// True where the CPU has AVX2 and FMA (detected once).
#[cfg(target_arch = "x86_64")]
#[must_use]
pub fn avx2_fma() -> bool {
    static HAS: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *HAS.get_or_init(|| {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    })
}

/// `simd_dispatch!(twin, portable)`: the value of `twin` (a call of a function
/// compiled with `#[target_feature(enable = "avx2,fma")]`) where the CPU has
/// both ([`avx2_fma`]), else of `portable`; on other architectures always
/// `portable`. The twin is expanded inside the `unsafe` block on purpose: its
/// only requirement is the CPU feature this checks (clippy's
/// `macro_metavars_in_unsafe` is allowed for that reason); pass nothing else.
#[macro_export]
macro_rules! simd_dispatch {
    ($twin:expr, $portable:expr) => {{
        #[cfg(target_arch = "x86_64")]
        {
            if $crate::model::simd::avx2_fma() {
                // SAFETY: the CPU has AVX2 and FMA (checked just above), the
                // only requirement of calling a function compiled for them.
                #[allow(unsafe_code, clippy::macro_metavars_in_unsafe)]
                unsafe {
                    $twin
                }
            } else {
                $portable
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $portable
        }
    }};
}
