//! The mutator of the pickle parsers' mutation tests: seeded, so a failing
//! round replays exactly. One file for the crate's unit tests and the
//! integration tests on the real folds (which include it by path).

/// A tiny deterministic PRNG (xorshift64*), so mutation tests need no
/// dependency and replay exactly from their seed.
pub(crate) struct XorShift(u64);

impl XorShift {
    pub(crate) fn new(seed: u64) -> Self {
        XorShift(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }

    pub(crate) fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// Uniform-enough in `0..n` (n > 0).
    pub(crate) fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Bytes that are opcodes or argument syntax, so mutations reach deep.
const INTERESTING: &[u8] =
    b"(.012FIJKLMNRSTUVXabcdeghijlopqrstu}])\n'\"\\\x80\x81\x85\x86\x87\x88\x89\x8a\x8b\x93\x94\x95\xff\x00";

/// One random corruption: byte overwrite, truncation, insertion,
/// deletion or duplication of a chunk.
pub(crate) fn mutate(input: &[u8], rng: &mut XorShift) -> Vec<u8> {
    let mut out = input.to_vec();
    let rounds = 1 + rng.below(4);
    for _ in 0..rounds {
        let len = out.len().max(1);
        let at = rng.below(len);
        let byte = if rng.below(2) == 0 { INTERESTING[rng.below(INTERESTING.len())] } else { rng.next() as u8 };
        match rng.below(5) {
            0 => {
                if let Some(b) = out.get_mut(at) {
                    *b = byte;
                }
            }
            1 => out.truncate(at),
            2 => out.insert(at.min(out.len()), byte),
            3 => {
                let end = (at + 1 + rng.below(16)).min(out.len());
                out.drain(at.min(end)..end);
            }
            _ => {
                let end = (at + 1 + rng.below(64)).min(out.len());
                let chunk = out.get(at.min(end)..end).unwrap_or_default().to_vec();
                let to = rng.below(out.len() + 1);
                out.splice(to..to, chunk);
            }
        }
    }
    out
}
