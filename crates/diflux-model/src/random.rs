//! The project's one random number generator, SplitMix64 (Steele, Lea and Flood, 2014).
//!
//! It is deterministic: a seed reproduces a sweep, a test or a simulated night bit for bit,
//! on every machine. It is small and fast, and its output passes the usual statistical test
//! batteries, which is all that simulated noise needs; it is not for anything secret.

use std::f64::consts::TAU;

/// The increment of SplitMix64's counter: 2⁶⁴ divided by the golden ratio, made odd.
pub const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The first multiplier of SplitMix64's output function.
const MIX_1: u64 = 0xBF58_476D_1CE4_E5B9;

/// The second multiplier of SplitMix64's output function.
const MIX_2: u64 = 0x94D0_49BB_1331_11EB;

/// SplitMix64's output function: it scrambles a 64-bit word so that consecutive inputs give
/// unrelated outputs.
pub fn mix(word: u64) -> u64 {
    let mut z = word;
    z = (z ^ (z >> 30)).wrapping_mul(MIX_1);
    z = (z ^ (z >> 27)).wrapping_mul(MIX_2);
    z ^ (z >> 31)
}

/// Turns 64 random bits into a number uniform in [0, 1), from their top 53 bits (all that
/// an `f64` mantissa holds).
pub fn unit_interval(bits: u64) -> f64 {
    (bits >> 11) as f64 / (1u64 << 53) as f64
}

/// Returns a number uniform in [0, 1) that depends only on `seed` and `stream`.
///
/// It needs no generator state, so draws can be made in any order: each night of a benchmark
/// takes its own numbers from its seed, whichever nights run first.
pub fn keyed_unit(seed: u64, stream: u64) -> f64 {
    let key = seed
        .wrapping_mul(GAMMA)
        .wrapping_add(stream.wrapping_mul(MIX_1));
    unit_interval(mix(key))
}

/// A SplitMix64 generator: a 64-bit counter advanced by [`GAMMA`] and scrambled by [`mix`].
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// Creates a generator whose stream is fixed by `seed`.
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// Returns the next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix(self.state)
    }

    /// Returns the next number uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        unit_interval(self.next_u64())
    }

    /// Returns the next number uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next_f64()
    }

    /// Returns the next number uniform in [−bound, bound].
    pub fn symmetric(&mut self, bound: f64) -> f64 {
        bound * (2.0 * self.next_f64() - 1.0)
    }

    /// Returns the next waiting time of a Poisson process whose events come `mean` apart on
    /// average (an exponential deviate of that mean).
    pub fn exponential(&mut self, mean: f64) -> f64 {
        -(1.0 - self.next_f64()).ln() * mean
    }

    /// Returns two independent standard normal deviates made from the next two uniform
    /// numbers by the Box–Muller transform: the cosine one first, then the sine one.
    pub fn normal_pair(&mut self) -> (f64, f64) {
        // A uniform draw of exactly 0 (one in 2⁵³) would give an infinite radius.
        let u1 = self.next_f64().max(f64::MIN_POSITIVE);
        let u2 = self.next_f64();
        let r = (-2.0 * u1.ln()).sqrt();
        let (sin, cos) = (TAU * u2).sin_cos();
        (r * cos, r * sin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_is_splitmix64() {
        // The known answers of the reference algorithm (splitmix64.c) for seeds 0 and 1234567.
        let mut g = SplitMix64::new(0);
        assert_eq!(g.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(g.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(g.next_u64(), 0x06C4_5D18_8009_454F);
        let mut g = SplitMix64::new(1_234_567);
        assert_eq!(g.next_u64(), 0x599E_D017_FB08_FC85);
        assert_eq!(g.next_u64(), 0x2C73_F084_5854_0FA5);
    }

    #[test]
    fn uniform_draws_stay_in_their_intervals() {
        let mut g = SplitMix64::new(1);
        for _ in 0..10_000 {
            assert!((0.0..1.0).contains(&g.next_f64()));
            assert!((-2.0..2.0).contains(&g.range(-2.0, 2.0)));
            assert!((-3.0..=3.0).contains(&g.symmetric(3.0)));
            assert!((0.0..1.0).contains(&keyed_unit(g.next_u64(), 7)));
        }
        assert_eq!(unit_interval(u64::MAX), 1.0 - 2f64.powi(-53));
        assert_eq!(unit_interval(0), 0.0);
    }

    #[test]
    fn normal_deviates_have_unit_variance() {
        let mut g = SplitMix64::new(1);
        let n = 20_000;
        let xs: Vec<f64> = (0..n / 2)
            .flat_map(|_| {
                let (a, b) = g.normal_pair();
                [a, b]
            })
            .collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
    }

    #[test]
    fn keyed_draws_differ_between_streams_and_seeds() {
        assert_ne!(keyed_unit(10_007, 1), keyed_unit(10_007, 2));
        assert_ne!(keyed_unit(10_007, 1), keyed_unit(17_926, 1));
        assert_eq!(keyed_unit(10_007, 1), keyed_unit(10_007, 1));
    }
}
