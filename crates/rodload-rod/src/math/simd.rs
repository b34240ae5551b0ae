//! Whether numerical kernels can run with AVX2 and FMA.
//!
//! The kernels (the QR of the solver) use `f64::mul_add`, which is exactly rounded with or
//! without the FMA instruction, or in the AVX2 build the same fused operations as intrinsics,
//! so the version compiled for AVX2 and FMA and the portable one give the same bits; only the
//! speed differs (the portable build targets baseline x86-64, where `mul_add` is a library
//! call).

/// True when the CPU has AVX2 and FMA (x86-64 only).
#[inline]
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
