//! Scalar functions the generated code and the runtime share. `libm` supplies the
//! transcendental functions; its `sqrt` on x86-64 is inline SSE assembly, which in a build with
//! AVX enabled (`-C target-cpu=native`) mixes legacy and VEX encodings and stalls every
//! neighbouring vector instruction. The square root here is the SSE2 intrinsic instead, which the
//! compiler encodes to match the surrounding code (and which is exact, as IEEE 754 requires).

/// √x (NaN for x < 0, as IEEE 754 requires).
#[inline]
pub fn sqrt(x: f64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_mm_cvtsd_f64, _mm_set_sd, _mm_sqrt_pd};
        // SAFETY: the intrinsics need SSE2, which every x86-64 processor has (it is part of the
        // target's baseline, so the feature is statically enabled); they touch no memory.
        unsafe { _mm_cvtsd_f64(_mm_sqrt_pd(_mm_set_sd(x))) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        libm::sqrt(x)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn sqrt_agrees_with_libm_bit_for_bit() {
        // Both are correctly rounded, so they agree exactly; also the special values.
        let mut x = 1e-300;
        while x < 1e300 {
            for v in [x, x * 1.37, x * 2.999] {
                assert_eq!(super::sqrt(v).to_bits(), libm::sqrt(v).to_bits(), "{v:e}");
            }
            x *= 7.3;
        }
        assert!(super::sqrt(-1.0).is_nan());
        assert_eq!(super::sqrt(0.0), 0.0);
        assert_eq!(super::sqrt(f64::INFINITY), f64::INFINITY);
        assert!(super::sqrt(f64::NAN).is_nan());
    }
}
