//! The transcendental functions of every FMU, from the pure-Rust `libm` crate.
//!
//! `f64::sin` and friends call the platform's C library: glibc picks FMA variants by CPU at run
//! time, msvcrt's `sin` is off by up to 2e4 ulp for large arguments and mingw's `fma` is not
//! correctly rounded. Through here an FMU computes the same bits on every platform and CPU it
//! ships for. `sqrt`, `abs`, `floor` and the like are exact everywhere and stay `f64` methods;
//! `mul_add` is not used. `tests/deterministic_math.rs` keeps the rest of the crate off the
//! platform's functions.
//!
//! The feature `platform-maths` routes these to the C library instead, only so that
//! `tools/bench --maths` can measure what libm costs per step; no shipped build enables it.

#[cfg(not(feature = "platform-maths"))]
use libm as imp;

#[cfg(feature = "platform-maths")]
mod imp {
    pub fn sin(x: f64) -> f64 {
        x.sin()
    }
    pub fn cos(x: f64) -> f64 {
        x.cos()
    }
    pub fn sincos(x: f64) -> (f64, f64) {
        x.sin_cos()
    }
    pub fn exp(x: f64) -> f64 {
        x.exp()
    }
    pub fn log(x: f64) -> f64 {
        x.ln()
    }
    pub fn pow(x: f64, y: f64) -> f64 {
        x.powf(y)
    }
    pub fn cbrt(x: f64) -> f64 {
        x.cbrt()
    }
}

#[inline]
pub fn sin(x: f64) -> f64 {
    imp::sin(x)
}

#[inline]
pub fn cos(x: f64) -> f64 {
    imp::cos(x)
}

/// (sin x, cos x), the same bits as [`sin`] and [`cos`] apart.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    imp::sincos(x)
}

#[inline]
pub fn exp(x: f64) -> f64 {
    imp::exp(x)
}

/// Natural logarithm.
#[inline]
pub fn ln(x: f64) -> f64 {
    imp::log(x)
}

/// x^y
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    imp::pow(x, y)
}

#[inline]
pub fn cbrt(x: f64) -> f64 {
    imp::cbrt(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[cfg(not(feature = "platform-maths"))]
    fn sin_cos_is_sin_and_cos_bit_for_bit() {
        for k in -2000..2000 {
            let x = k as f64 * 0.37 + 1e-3;
            assert_eq!(sin_cos(x), (sin(x), cos(x)), "x = {x}");
        }
    }

    #[test]
    fn known_values() {
        assert_eq!(sin(0.0), 0.0);
        assert_eq!(cos(0.0), 1.0);
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(ln(1.0), 0.0);
        assert_eq!(powf(2.0, 10.0), 1024.0);
        assert_eq!(cbrt(27.0), 3.0);
        assert_eq!(powf(0.0, 0.8), 0.0);
        // Against correctly rounded references (to 1 ulp): sin(1e6) = -0.34999350217129294...
        assert!((sin(1.0e6) - -0.349_993_502_171_292_9).abs() <= f64::EPSILON);
        assert!((exp(-0.3) - 0.740_818_220_681_717_8).abs() <= f64::EPSILON);
    }
}
