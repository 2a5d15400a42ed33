//! numpy's `exp` for float64 on AVX-512 machines.
//!
//! numpy's Linux wheels compute `np.exp` on float64 with Intel's SVML (`__svml_exp8_ha`, BSD-3,
//! vendored in numpy's `umath/svml`) wherever the CPU has AVX512_SKX, and with the C library's
//! `exp` elsewhere; the two differ in the last bit for ≈ 4.6% of inputs. mpe2's boundary penalty
//! (`bound()`, simple_tag and simple_world_comm) calls `np.exp`, so reproducing mpe2 bit for bit
//! on such a machine needs SVML's algorithm: [`svml_exp`] is that algorithm lane by lane (its
//! table, polynomial and rounding steps), in scalar f64 with exact fused multiply-adds.
//! [`Exp`] says which one a world uses; the default is the C library's, which makes results
//! independent of the CPU.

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
}
