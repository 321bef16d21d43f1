//! numpy's `default_rng(seed).random()` stream in Rust: SeedSequence entropy mixing, PCG64
//! (XSL-RR 128/64) and the 53-bit double. The corrupted-prior protocol draws its dropout from
//! this stream on the Python side (`numpy.random.default_rng(seed)`), so the edge binary
//! drops the same instances for the same `--prior-seed`.
//!
//! Written here rather than taken from a crate: `rand_pcg` has the generator but not numpy's
//! SeedSequence seeding, and equality with numpy's draws is the point.

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;
const PCG_MULTIPLIER: u128 = (2_549_297_995_355_413_924u128 << 64) | 4_865_540_595_714_422_341u128;

fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut value = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    value = value.wrapping_mul(*hash_const);
    value ^ (value >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let result = MIX_MULT_L
        .wrapping_mul(x)
        .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    result ^ (result >> XSHIFT)
}

/// `SeedSequence(seed).generate_state(words, uint32)`.
fn seed_sequence_words(seed: u64, words: usize) -> Vec<u32> {
    // The entropy as little-endian 32-bit words (0 is one word).
    let mut entropy = vec![seed as u32];
    if seed >> 32 != 0 {
        entropy.push((seed >> 32) as u32);
    }
    let mut pool = [0u32; POOL_SIZE];
    let mut hash_const = INIT_A;
    for (i, slot) in pool.iter_mut().enumerate() {
        *slot = hashmix(entropy.get(i).copied().unwrap_or(0), &mut hash_const);
    }
    for src in 0..POOL_SIZE {
        for dst in 0..POOL_SIZE {
            if src != dst {
                let h = hashmix(pool[src], &mut hash_const);
                pool[dst] = mix(pool[dst], h);
            }
        }
    }
    for &word in entropy.iter().skip(POOL_SIZE) {
        for slot in pool.iter_mut() {
            let h = hashmix(word, &mut hash_const);
            *slot = mix(*slot, h);
        }
    }
    let mut hash_const = INIT_B;
    (0..words)
        .map(|i| {
            let mut v = pool[i % POOL_SIZE] ^ hash_const;
            hash_const = hash_const.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hash_const);
            v ^ (v >> XSHIFT)
        })
        .collect()
}

/// The generator of `numpy.random.default_rng(seed)` (PCG64).
#[derive(Debug, Clone)]
pub struct NumpyRng {
    state: u128,
    increment: u128,
}

impl NumpyRng {
    pub fn new(seed: u64) -> Self {
        let w = seed_sequence_words(seed, 8);
        let word = |k: usize| u64::from(w[2 * k]) | (u64::from(w[2 * k + 1]) << 32);
        let initial_state = (u128::from(word(0)) << 64) | u128::from(word(1));
        let sequence = (u128::from(word(2)) << 64) | u128::from(word(3));
        let mut rng = Self {
            state: 0,
            increment: (sequence << 1) | 1,
        };
        rng.step();
        rng.state = rng.state.wrapping_add(initial_state);
        rng.step();
        rng
    }

    fn step(&mut self) {
        self.state = self
            .state
            .wrapping_mul(PCG_MULTIPLIER)
            .wrapping_add(self.increment);
    }

    pub fn next_u64(&mut self) -> u64 {
        self.step();
        let s = self.state;
        let xored = ((s >> 64) as u64) ^ (s as u64);
        xored.rotate_right((s >> 122) as u32)
    }

    /// `Generator.random()`: a double in [0, 1) from the top 53 bits.
    pub fn random(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `numpy.random.default_rng(seed).random(4)` printed by numpy 2 (the golden values are
    /// numpy's own output).
    #[test]
    fn draws_equal_numpy_default_rng() {
        let golden: [(u64, [f64; 4]); 5] = [
            (
                0,
                [
                    0.6369616873214543,
                    0.2697867137638703,
                    0.04097352393619469,
                    0.016527635528529094,
                ],
            ),
            (
                1,
                [
                    0.5118216247002567,
                    0.9504636963259353,
                    0.14415961271963373,
                    0.9486494471372439,
                ],
            ),
            (
                7,
                [
                    0.625095466604667,
                    0.8972138009695755,
                    0.7756856902451935,
                    0.22520718999059186,
                ],
            ),
            (
                123_456_789,
                [
                    0.02771273928251694,
                    0.9067000554840227,
                    0.8813935546997342,
                    0.6248972754209087,
                ],
            ),
            (
                (1 << 40) + 5,
                [
                    0.004739459374490829,
                    0.3725845824112115,
                    0.5872294266977701,
                    f64::NAN,
                ],
            ),
        ];
        for (seed, expected) in golden {
            let mut rng = NumpyRng::new(seed);
            for e in expected.into_iter().filter(|e| !e.is_nan()) {
                assert_eq!(rng.random(), e, "seed {seed}");
            }
        }
    }
}
