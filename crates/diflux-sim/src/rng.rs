//! The simulator's random numbers: the project's SplitMix64 with Gaussian draws, so that a
//! seed reproduces a run.

use diflux_model::random::{GAMMA, SplitMix64};

/// A seeded generator of uniform and Gaussian numbers for the simulated physics and faults.
#[derive(Debug, Clone)]
pub struct Rng {
    source: SplitMix64,
    // Box–Muller makes deviates in pairs: the second one waits here for the next draw.
    spare: Option<f64>,
}

impl Rng {
    /// Creates a generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self {
            // The offset gives a simulator a stream of its own, apart from the paper sweeps
            // and tests that seed SplitMix64 with the same small numbers.
            source: SplitMix64::new(seed ^ GAMMA),
            spare: None,
        }
    }

    /// Returns the next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.source.next_u64()
    }

    /// Returns a number uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.source.next_f64()
    }

    /// Returns an exponential waiting time of mean `mean`.
    pub fn exponential(&mut self, mean: f64) -> f64 {
        self.source.exponential(mean)
    }

    /// Returns a number uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        self.source.range(a, b)
    }

    /// Returns a standard normal deviate.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (first, second) = self.source.normal_pair();
        self.spare = Some(second);
        first
    }

    /// Returns a normal deviate with standard deviation `sigma`; a `sigma` of 0 gives exactly 0
    /// without drawing.
    pub fn gauss(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 {
            0.0
        } else {
            sigma * self.normal()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_are_right() {
        let mut r = Rng::new(1);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
        let u: Vec<f64> = (0..n).map(|_| r.range(-2.0, 2.0)).collect();
        assert!(u.iter().all(|x| (-2.0..2.0).contains(x)));
        assert_eq!(Rng::new(5).next_u64(), Rng::new(5).next_u64());
        assert_eq!(r.gauss(0.0), 0.0);
    }

    #[test]
    fn a_pair_of_deviates_is_used_whole() {
        let mut r = Rng::new(9);
        let mut g = SplitMix64::new(9 ^ GAMMA);
        let (a, b) = g.normal_pair();
        assert_eq!((r.normal(), r.normal()), (a, b));
        assert_eq!(r.uniform(), g.next_f64());
    }
}
