//! Seeded random numbers.
//!
//! One generator type everywhere: numpy's PCG64 (128-bit LCG, XSL-RR output) seeded through
//! numpy's `SeedSequence`, so `Pcg64::from_seed_u64(s)` reproduces
//! `numpy.random.Generator(PCG64(SeedSequence(s)))` bit for bit (`mpe-spec.md` §2.3). Its
//! state is two integers, so checkpoints store it exactly.

use rand::RngCore;
use serde::{Deserialize, Serialize};

const PCG_MULT: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;
const INIT_A: u32 = 0x43B0_D7E5;
const MULT_A: u32 = 0x931E_8875;
const INIT_B: u32 = 0x8B51_F9DD;
const MULT_B: u32 = 0x58F3_8DED;
const MIX_MULT_L: u32 = 0xCA01_F9DD;
const MIX_MULT_R: u32 = 0x4973_F715;
const POOL: usize = 4;

/// numpy-compatible PCG64.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pcg64 {
    /// Stored as strings: JSON numbers cannot hold 128-bit integers.
    #[serde(with = "u128_str")]
    state: u128,
    #[serde(with = "u128_str")]
    inc: u128,
    /// numpy's buffered upper half of a u64, for the next 32-bit draw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    buf32: Option<u32>,
}

mod u128_str {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(v: &u128, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format!("{v:#x}"))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u128, D::Error> {
        let s = String::deserialize(d)?;
        let hex = s.strip_prefix("0x").unwrap_or(&s);
        u128::from_str_radix(hex, 16).map_err(serde::de::Error::custom)
    }
}

/// numpy `SeedSequence(seed).generate_state(8, uint32)` as four u64 words.
fn seed_sequence(seed: u64) -> [u64; 4] {
    let mut entropy = vec![seed as u32];
    if seed >> 32 != 0 {
        entropy.push((seed >> 32) as u32);
    }
    let mut h = INIT_A;
    let mut hashmix = |v: u32| {
        let mut v = v ^ h;
        h = h.wrapping_mul(MULT_A);
        v = v.wrapping_mul(h);
        v ^ (v >> 16)
    };
    let mix = |x: u32, y: u32| {
        let r = MIX_MULT_L
            .wrapping_mul(x)
            .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
        r ^ (r >> 16)
    };
    let mut pool = [0u32; POOL];
    for (i, p) in pool.iter_mut().enumerate() {
        *p = hashmix(entropy.get(i).copied().unwrap_or(0));
    }
    for src in 0..POOL {
        for dst in 0..POOL {
            if src != dst {
                let hv = hashmix(pool[src]);
                pool[dst] = mix(pool[dst], hv);
            }
        }
    }
    for &e in entropy.iter().skip(POOL) {
        for p in pool.iter_mut() {
            let hv = hashmix(e);
            *p = mix(*p, hv);
        }
    }
    let mut h = INIT_B;
    let mut words = [0u32; 8];
    for (i, w) in words.iter_mut().enumerate() {
        let mut v = pool[i % POOL] ^ h;
        h = h.wrapping_mul(MULT_B);
        v = v.wrapping_mul(h);
        *w = v ^ (v >> 16);
    }
    std::array::from_fn(|i| words[2 * i] as u64 | ((words[2 * i + 1] as u64) << 32))
}

impl Pcg64 {
    /// The generator numpy builds from `SeedSequence(seed)`.
    pub fn from_seed_u64(seed: u64) -> Self {
        let s = seed_sequence(seed);
        let initstate = ((s[0] as u128) << 64) | s[1] as u128;
        let initseq = ((s[2] as u128) << 64) | s[3] as u128;
        let mut rng = Self {
            state: 0,
            inc: (initseq << 1) | 1,
            buf32: None,
        };
        rng.step();
        rng.state = rng.state.wrapping_add(initstate);
        rng.step();
        rng
    }

    /// An independent stream derived from this seed and a purpose tag (e.g. env vs. learner).
    pub fn derived(seed: u64, stream: u64) -> Self {
        Self::from_seed_u64(seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15))
    }

    #[inline]
    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// numpy `random()`: a double in [0, 1) with 53 random bits.
    #[inline]
    pub fn next_double(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// numpy `uniform(lo, hi)`: `lo + (hi − lo)·d`.
    #[inline]
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_double()
    }

    /// A float32 in [0, 1) with 24 random bits.
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / 16_777_216.0)
    }

    /// numpy's `next_uint32`: the buffered upper half of the last u64 if there is one, else
    /// the lower half of a fresh u64 (buffering its upper half).
    pub fn next_u32_numpy(&mut self) -> u32 {
        if let Some(u) = self.buf32.take() {
            return u;
        }
        let x = self.next_u64();
        self.buf32 = Some((x >> 32) as u32);
        x as u32
    }

    /// numpy `Generator.integers(n)` / `choice` of `n` items (0 < n < 2^32): Lemire's method
    /// on buffered 32-bit draws (`mpe-spec.md` §2.3).
    /// One item (`n == 1`) draws nothing, as numpy returns the only value without a draw.
    pub fn integers_u32(&mut self, n: u32) -> u32 {
        if n == 1 {
            return 0;
        }
        let mut m = self.next_u32_numpy() as u64 * n as u64;
        if (m as u32) < n {
            let threshold = n.wrapping_neg() % n;
            while (m as u32) < threshold {
                m = self.next_u32_numpy() as u64 * n as u64;
            }
        }
        (m >> 32) as u32
    }

    /// Uniform integer in `0..n` (n > 0), Lemire's method on 64 bits without bias.
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        let mut m = (self.next_u64() as u128) * (n as u128);
        if (m as u64) < n {
            let threshold = n.wrapping_neg() % n;
            while (m as u64) < threshold {
                m = (self.next_u64() as u128) * (n as u128);
            }
        }
        (m >> 64) as u64
    }
}

impl RngCore for Pcg64 {
    #[inline]
    fn next_u32(&mut self) -> u32 {
        self.next_u64() as u32
    }

    #[inline]
    fn next_u64(&mut self) -> u64 {
        self.step();
        let x = ((self.state >> 64) as u64) ^ (self.state as u64);
        x.rotate_right((self.state >> 122) as u32)
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let v = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn below_stays_in_range_and_hits_every_value() {
        let mut rng = Pcg64::from_seed_u64(3);
        let mut seen = [0u32; 7];
        for _ in 0..7000 {
            seen[rng.below(7) as usize] += 1;
        }
        assert!(seen.iter().all(|&c| c > 800 && c < 1200), "{seen:?}");
    }

    #[test]
    fn buffered_32_bit_draws_match_numpy() {
        // numpy: rng = default_rng(5); integers(2), random(), integers(2), integers(3),
        // choice(5) -> [1, 0.8079407897364937, 1, 1, 2]; and integers(7) six times from a
        // fresh default_rng(5) -> [4, 5, 0, 5, 3, 3]
        let mut r = Pcg64::from_seed_u64(5);
        assert_eq!(r.integers_u32(2), 1);
        assert_eq!(r.next_double(), 0.8079407897364937);
        assert_eq!(
            [r.integers_u32(2), r.integers_u32(3), r.integers_u32(5)],
            [1, 1, 2]
        );
        let mut r = Pcg64::from_seed_u64(5);
        let v: Vec<u32> = (0..6).map(|_| r.integers_u32(7)).collect();
        assert_eq!(v, [4, 5, 0, 5, 3, 3]);
        // the buffered half survives a checkpoint
        let mut r = Pcg64::from_seed_u64(8);
        r.integers_u32(2);
        let mut back: Pcg64 = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back.integers_u32(1000), r.integers_u32(1000));
    }

    #[test]
    fn state_round_trips_through_json() {
        let mut rng = Pcg64::from_seed_u64(99);
        rng.next_u64();
        let s = serde_json::to_string(&rng).unwrap();
        let mut back: Pcg64 = serde_json::from_str(&s).unwrap();
        assert_eq!(back.next_u64(), rng.next_u64());
    }
}
