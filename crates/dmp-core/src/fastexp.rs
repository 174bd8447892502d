//! A branch-free `exp` for the basis functions, accurate to 3e−13 on the range they use.
//!
//! The standard library's `exp` is a call into libm that the compiler cannot inline or
//! vectorise; the basis needs about ten of them per sample, which made them most of a rollout's
//! time. This one is plain arithmetic (Cody–Waite range reduction, a degree-10 Taylor
//! polynomial, exponent bits), so loops over it vectorise.

const LOG2_E: f64 = std::f64::consts::LOG2_E;
/// ln 2 split in a high part exact in few bits and the remainder (Cody–Waite).
const LN2_HI: f64 = 6.931_471_803_691_238_2e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// Adding and subtracting 1.5·2⁵² rounds a double to the nearest integer.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

/// `e^x` for `x ∈ [−700, 0]` (relative error ≤ 3e−13); smaller `x` gives 0.
#[inline(always)]
#[must_use]
pub fn exp_neg(x: f64) -> f64 {
    let x = x.max(-700.0);
    let shifted = x * LOG2_E + ROUND_MAGIC;
    let k = shifted - ROUND_MAGIC;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Horner form of Σ rⁿ/n!, n ≤ 10: the truncation error for |r| ≤ ln2/2 is below 3e−13,
    // far below what the basis needs (a weight of 1e3 mm moves by 3e−10 mm).
    let mut p = 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    // 2^k through the exponent bits. `shifted` holds k in its low mantissa bits (above the
    // 2⁵¹ of the magic number, which the shift drops); k + 1023 ∈ [13, 1023] fits the 11-bit
    // exponent. Integer ops only, so the compiler vectorises it (a float→int cast would not).
    let bits = shifted.to_bits().wrapping_add(1023) << 52;
    p * f64::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_std_exp() {
        let mut worst: f64 = 0.0;
        let mut x: f64 = 0.0;
        while x > -700.0 {
            let want = x.exp();
            let got = exp_neg(x);
            worst = worst.max(((got - want) / want).abs());
            x -= 0.001_37;
        }
        assert!(worst < 3e-13, "worst relative error {worst:e}");
        assert_eq!(exp_neg(0.0), 1.0);
    }
}
