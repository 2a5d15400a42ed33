//! numpy's `exp` and `arctan2` for float64 on AVX-512 machines.
//!
//! numpy's Linux wheels compute `np.exp` on float64 with Intel's SVML (`__svml_exp8_ha`, BSD-3,
//! vendored in numpy's `umath/svml`) wherever the CPU has AVX512_SKX, and with the C library's
//! `exp` elsewhere; the two differ in the last bit for ≈ 4.6% of inputs. mpe2's boundary penalty
//! (`bound()`, simple_tag and simple_world_comm) calls `np.exp`, so reproducing mpe2 bit for bit
//! on such a machine needs SVML's algorithm: [`svml_exp`] is that algorithm lane by lane (its
//! table, polynomial and rounding steps), in scalar f64 with exact fused multiply-adds.
//! [`Exp`] says which one a world uses; the default is the C library's, which makes results
//! independent of the CPU.
//!
//! `np.arctan2` is SVML's `__svml_atan28_ha` there too (≈ 7.8% of inputs differ from the C
//! library's `atan2` in the last bit); simple_formation's target angle calls it, and
//! [`svml_atan2`] is that algorithm lane by lane the same way.

use serde::{Deserialize, Serialize};

/// Which `exp` the boundary penalty uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exp {
    /// The C library's `exp` (numpy without AVX-512, the original MPE's numpy, and every CPU
    /// alike).
    #[default]
    Libm,
    /// SVML's `__svml_exp8_ha`, numpy's on AVX-512 CPUs.
    Svml,
}

impl Exp {
    pub fn exp(self, x: f64) -> f64 {
        match self {
            Exp::Libm => x.exp(),
            Exp::Svml => svml_exp(x),
        }
    }

    /// `np.arctan2(y, x)` as the same numpy computes it (SVML's with `Svml`).
    pub fn atan2(self, y: f64, x: f64) -> f64 {
        match self {
            Exp::Libm => y.atan2(x),
            Exp::Svml => svml_atan2(y, x),
        }
    }
}

/// How numpy's `np.linalg.norm` of a 2-vector sums its dot product (OpenBLAS's `ddot` on two
/// values): the second product fused into the first (`fma(y, y, x·x)`, seen on Intel AVX-512
/// machines, where the golden traces were recorded) or the two rounded products added (seen on
/// an AMD EPYC with AVX2). `eamarl._env` asks the installed numpy which.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dot {
    #[default]
    Fused,
    Plain,
}

impl Dot {
    /// `np.linalg.norm(d)` for a 2-vector `d`.
    #[inline]
    pub fn norm2(self, d: [f64; 2]) -> f64 {
        match self {
            Dot::Fused => d[1].mul_add(d[1], d[0] * d[0]).sqrt(),
            Dot::Plain => (d[0] * d[0] + d[1] * d[1]).sqrt(),
        }
    }
}

// __svml_dexp_ha_data_internal_avx512: 2^(j/16) = Th[j]·(1 + Tlr[j]), j = 0..16
const TH: [u64; 16] = [
    0x3FF0000000000000,
    0x3FF0B5586CF9890F,
    0x3FF172B83C7D517B,
    0x3FF2387A6E756238,
    0x3FF306FE0A31B715,
    0x3FF3DEA64C123422,
    0x3FF4BFDAD5362A27,
    0x3FF5AB07DD485429,
    0x3FF6A09E667F3BCD,
    0x3FF7A11473EB0187,
    0x3FF8ACE5422AA0DB,
    0x3FF9C49182A3F090,
    0x3FFAE89F995AD3AD,
    0x3FFC199BDD85529C,
    0x3FFD5818DCFBA487,
    0x3FFEA4AFA2A490DA,
];
const TLR: [u64; 16] = [
    0x0000000000000000,
    0x3C979AA65D837B6D,
    0xBC801B15EAA59348,
    0x3C968EFDE3A8A894,
    0x3C834D754DB0ABB6,
    0x3C859F48A72A4C6D,
    0x3C7690CEBB7AAFB0,
    0x3C9063E1E21C5409,
    0xBC93B3EFBF5E2228,
    0xBC7B32DCB94DA51D,
    0x3C8DB72FC1F0EAB4,
    0x3C71AFFC2B91CE27,
    0x3C8C1A7792CB3387,
    0x3C736EAE30AF0CB3,
    0x3C74A385A63D07A7,
    0xBC8FF7128FD391F0,
];
const L2E: u64 = 0x3FF71547652B82FE; // log2(e)
const SHIFTER: u64 = 0x42F8000000003FF0; // 1.5·2^48 + 1023: x·log2(e) to 1/16, biased
const LN2_HI: u64 = 0x3FE62E42FEFA39EF;
const LN2_LO: u64 = 0x3C7ABC9E3B39803F;
const C: [u64; 6] = [
    0x3FEFFFFFFFFFFF70, // c1
    0x3FE000000000D008, // c2
    0x3FC5555553939732, // c3
    0x3FA55557242D68FE, // c4
    0x3F81101CBBC265C0, // c5
    0x3F57411836940C04, // c6
];
/// |x| at or above this (and NaN) leave the vector path for SVML's scalar callout.
const THRESHOLD: u64 = 0x40861DA04CBAFE44; // 707.70…

fn f(bits: u64) -> f64 {
    f64::from_bits(bits)
}

/// `__svml_exp8_ha` for one lane. Inputs with |x| ≥ 707.7 or NaN go to SVML's scalar callout
/// there; here to the C library's `exp` (infinite, zero or subnormal results, where the two
/// agree but for subnormals, which MPE never reaches).
pub fn svml_exp(x: f64) -> f64 {
    if x.is_nan() || x.abs() >= f(THRESHOLD) {
        return x.exp();
    }
    let s = f(SHIFTER);
    // t = x·log2(e) + S rounded toward zero (vfmadd213pd {rz-sae}): the rounded-to-nearest FMA,
    // one ulp down where it rounded up (the exact error's sign from a second FMA; S − t is
    // exact). t is positive and normal here.
    let t_rn = x.mul_add(f(L2E), s);
    let err = x.mul_add(f(L2E), s - t_rn);
    let t = if err < 0.0 {
        f64::from_bits(t_rn.to_bits() - 1)
    } else {
        t_rn
    };
    let n = t - s; // N: x·log2(e) truncated to a multiple of 1/16 (exact)
    let j = (t.to_bits() & 15) as usize;
    let r = (-n).mul_add(f(LN2_HI), x); // x − N·ln2_hi
    let r = (-n).mul_add(f(LN2_LO), r); // − N·ln2_lo
    let r2 = r * r;
    let p56 = f(C[5]).mul_add(r, f(C[4]));
    let p34 = f(C[3]).mul_add(r, f(C[2]));
    let p12 = f(C[1]).mul_add(r, f(C[0]));
    let p36 = p56.mul_add(r2, p34);
    let p16 = p36.mul_add(r2, p12);
    let p = p16.mul_add(r, f(TLR[j]));
    let th = f(TH[j]);
    let y = th.mul_add(p, th); // Th·(1 + p)
    // vscalefpd: y·2^floor(N), a normal power of two here, so the product is exact
    let m = n.floor() as i64;
    y * f64::from_bits(((1023 + m) as u64) << 52)
}

// __svml_datan2_ha_data_internal: the reduction's breakpoints (7/16, 11/16, 19/16, 39/16),
// atan(0.5), atan(1), atan(1.5), atan(inf) as hi + lo, π as hi + lo, and the odd polynomial's
// coefficients, highest first (two interleaved Horner chains in R⁴).
const ATAN_HALF: (u64, u64) = (0x3FDDAC670561BB4F, 0x3C7A2B7F222F65E2);
const ATAN_ONE: (u64, u64) = (0x3FE921FB54442D18, 0x3C81A62633145C07);
const ATAN_THREE_HALVES: (u64, u64) = (0x3FEF730BD281F69B, 0x3C7007887AF0CBBD);
const ATAN_INF: (u64, u64) = (0x3FF921FB54442D18, 0x3C91A62633145C07);
const PI: (u64, u64) = (0x400921FB54442D18, 0x3CA1A64000000000);
const ODD_CHAIN: [u64; 6] = [
    0x3F8BE4FBE6733718,
    0x3FA6AD5558FE19C9,
    0x3FAE12F1EDF7C393,
    0x3FB3B132B731E73A,
    0x3FBC71C719F99F96,
    0x3FC9999999998F43,
];
const EVEN_CHAIN: [u64; 6] = [
    0xBFA04CD71F92185E,
    0xBFAA9E755CA13D23,
    0xBFB1108D326C68ED,
    0xBFB745D119677A4F,
    0xBFC2492492441A21,
    0xBFD5555555555552,
];

/// `vrcp14pd`: the CPU's 14-bit reciprocal estimate, which SVML refines by two Newton steps.
/// Where the CPU has no AVX-512 (and numpy uses the C library's `atan2` anyway), the exact
/// reciprocal stands in for it.
fn rcp14(b: f64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            #[target_feature(enable = "avx512f")]
            fn hw(b: f64) -> f64 {
                use std::arch::x86_64::*;
                let v = _mm_set_sd(b);
                _mm_cvtsd_f64(_mm_rcp14_sd(v, v))
            }
            // SAFETY: the CPU has AVX-512F, checked just above
            return unsafe { hw(b) };
        }
    }
    1.0 / b
}

/// `__svml_atan28_ha` for one lane. Arguments outside SVML's main path (a zero, a NaN, an
/// infinity, |x| or |y| below 2^-1020 or from 2^993 up) go to its scalar callout there, here to
/// the C library's `atan2` (which agrees with it on zeros, NaNs and infinities).
pub fn svml_atan2(y: f64, x: f64) -> f64 {
    let main_path =
        |v: f64| (0x0030_0000..0x7E00_0000).contains(&((v.abs().to_bits() >> 32) as u32));
    if !main_path(x) || !main_path(y) {
        return y.atan2(x);
    }
    let (ax, ay) = (x.abs(), y.abs());
    // which interval |y/x| is in, compared as SVML does (a breakpoint times |x| against |y|)
    let k5 = 0.4375 * ax < ay;
    let k1 = 0.6875 * ax < ay;
    let k2 = 1.1875 * ax < ay;
    let k3 = 2.4375 * ax < ay;
    // a = c·|y| − d·|x|, b = c·|x| + d·|y|: d the interval's base point, c = 0 beyond 39/16
    let (base, d): ((u64, u64), f64) = match (k3, k2, k1) {
        (true, _, _) => (ATAN_INF, 1.0),
        (false, true, _) => (ATAN_THREE_HALVES, 1.5),
        (false, false, true) => (ATAN_ONE, 1.0),
        _ => (ATAN_HALF, 0.5),
    };
    let (c_ax, c_ay) = if k3 { (0.0, 0.0) } else { (ax, ay) };
    let (a, b) = if k5 {
        ((-d).mul_add(ax, c_ay), d.mul_add(ay, c_ax))
    } else {
        (ay, ax)
    };
    // 1/b: the estimate, then two Newton steps
    let mut r0 = rcp14(b);
    let e = (-b).mul_add(r0, 1.0);
    r0 = e.mul_add(r0, r0);
    let e = (-b).mul_add(r0, 1.0);
    r0 = e.mul_add(r0, r0);
    // r = a/b as hi + lo
    let r = a * r0;
    let r2 = r * r;
    let r4 = r2 * r2;
    let mut lo = r0 * (-r).mul_add(b, a);
    if k5 {
        lo += f(base.1);
    }
    let mut odd = f(ODD_CHAIN[0]).mul_add(r4, f(ODD_CHAIN[1]));
    let mut even = f(EVEN_CHAIN[0]).mul_add(r4, f(EVEN_CHAIN[1]));
    for k in 2..6 {
        odd = odd.mul_add(r4, f(ODD_CHAIN[k]));
        even = even.mul_add(r4, f(EVEN_CHAIN[k]));
    }
    let poly = r2 * odd.mul_add(r2, even);
    let x_neg = x < 0.0;
    if x_neg {
        lo += -f(PI.1);
    }
    let mut res = r + poly.mul_add(r, lo);
    if k5 {
        res += f(base.0);
    }
    if x_neg {
        res = -res + f(PI.0);
    }
    if y.is_sign_negative() {
        -res.abs()
    } else {
        res
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `np.exp` of numpy 2.4.6 (PyPI wheel, SVML) on this project's AVX-512 machine, at inputs
    /// where it differs from the C library's `exp` (as bit patterns: x, np.exp(x)).
    #[test]
    fn matches_numpy_on_avx512_where_libm_differs() {
        for (x, want) in [
            (0x3FFC27231F8A9302u64, 0x40173D49AA3632F6u64),
            (0x3FF84A8698BBFD19, 0x40124183A2A9216A),
            (0x3FF3474E50B7868E, 0x400AB10EFA9C9996),
            (0x3FEDA933D4733BC1, 0x400436A1E5819D10),
            (0x400751802ABE659B, 0x403271EDD3F642E0),
            (0x3FB45712FE2CF588, 0x3FF152B861DBCB06),
        ] {
            let x = f64::from_bits(x);
            assert_eq!(svml_exp(x).to_bits(), want, "{x}");
            assert_ne!(
                x.exp().to_bits(),
                want,
                "{x}: libm agrees here, not a distinguishing input"
            );
        }
    }

    #[test]
    fn close_to_exp_and_exact_at_zero() {
        assert_eq!(svml_exp(0.0), 1.0);
        for k in 0..10_000 {
            let x = -20.0 + 40.0 * k as f64 / 10_000.0;
            let (a, b) = (svml_exp(x), x.exp());
            assert!(((a - b) / b).abs() < 3e-16, "{x}: {a} vs {b}");
        }
    }

    /// `np.arctan2` of numpy 2.4.6 (PyPI wheel, SVML) on this project's AVX-512 machine at
    /// inputs where it differs from the C library's `atan2` (bit patterns: y, x, result): exact
    /// where the CPU has AVX-512 (SVML's reciprocal estimate is the CPU's), within an ulp
    /// elsewhere.
    #[test]
    fn atan2_matches_numpy_on_avx512_where_libm_differs() {
        #[cfg(target_arch = "x86_64")]
        let exact = std::arch::is_x86_feature_detected!("avx512f");
        #[cfg(not(target_arch = "x86_64"))]
        let exact = false;
        for (y, x, want) in [
            (
                0x400344C8FBFB0F06u64,
                0xBFFB275D4B006318u64,
                0x40017A140AC57DB4u64,
            ),
            (0xBFED9DCCEE2B2268, 0xBFC7E0E75FD1AB00, 0xBFFC50AD0C9386B6),
            (0xBFF3DFD841BD68D5, 0x3FF5CD7F8B5A3A14, 0xBFE7A7389B233A18),
            (0x3FF7AA3401BFEA0C, 0xC0061451A9B5E1F1, 0x40053274503AA83E),
            (0xBFF1BD64616A83D7, 0xBFE41BC6B151A5E0, 0xC000B0FB9E7F5640),
            (0xC003DD37D63C0A87, 0x3FD79DE5305DB6C0, 0xBFF6C5AE12A71812),
            (0x3FFB3F05B24D1CE0, 0x3FEA4C2C1F3894B0, 0x3FF1F0525A7B85A4),
            (0xBFE08F5A4ADC6A78, 0x3FC5B3E5B4D6CD70, 0xBFF4111F138883FA),
        ] {
            let (y, x) = (f64::from_bits(y), f64::from_bits(x));
            assert_ne!(
                y.atan2(x).to_bits(),
                want,
                "{y} {x}: not a distinguishing input"
            );
            let got = svml_atan2(y, x);
            if exact {
                assert_eq!(got.to_bits(), want, "{y} {x}");
            } else {
                assert!(
                    (got - f64::from_bits(want)).abs() <= 2e-16 * got.abs(),
                    "{y} {x}"
                );
            }
        }
    }

    #[test]
    fn atan2_quadrants_and_special_arguments() {
        for k in 0..20_000 {
            let t = -std::f64::consts::PI + k as f64 * 3.1e-4;
            let (y, x) = (1.3 * t.sin(), 1.3 * t.cos());
            let (a, b) = (svml_atan2(y, x), y.atan2(x));
            assert!((a - b).abs() <= 4.5e-16, "{y} {x}: {a} vs {b}");
        }
        for (y, x) in [
            (0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
        ] {
            assert_eq!(svml_atan2(y, x).to_bits(), f64::atan2(y, x).to_bits());
        }
        assert!(svml_atan2(f64::NAN, 1.0).is_nan());
    }
}
