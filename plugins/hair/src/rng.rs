//! A tiny, reproducible random number generator for jitter (SplitMix64).
//!
//! Every follicle gets its own generator, seeded from the hair's `seed` and the follicle's
//! index in the distribution, so the jitter of one strand does not depend on how many
//! threads grew the others, nor on the order they ran in.

/// Sebastiano Vigna's SplitMix64: 64 bits of state, passes BigCrush, trivially seedable.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl SplitMix64 {
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64 { state: seed }
    }

    /// The generator for follicle `index` of a hair seeded with `seed`.
    pub fn for_follicle(seed: u64, index: u64) -> SplitMix64 {
        SplitMix64::new(mix(seed.wrapping_mul(GAMMA) ^ mix(index.wrapping_add(GAMMA))))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix(self.state)
    }

    /// Uniform in `[0, 1)`, with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[-1, 1)`.
    pub fn signed(&mut self) -> f64 {
        self.unit() * 2.0 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproducible_and_spread() {
        let a: Vec<u64> = (0..4).map(|_| SplitMix64::new(7).next_u64()).collect();
        assert!(a.iter().all(|&x| x == a[0]));
        // The reference value of SplitMix64 seeded with 0.
        assert_eq!(SplitMix64::new(0).next_u64(), 0xe220_a839_7b1d_cdaf);
        let mut r = SplitMix64::for_follicle(1, 2);
        let mean = (0..100_000).map(|_| r.unit()).sum::<f64>() / 100_000.0;
        assert!((mean - 0.5).abs() < 0.01, "{mean}");
        assert_ne!(SplitMix64::for_follicle(1, 2).next_u64(), SplitMix64::for_follicle(2, 2).next_u64());
        assert_ne!(SplitMix64::for_follicle(1, 2).next_u64(), SplitMix64::for_follicle(1, 3).next_u64());
    }
}
