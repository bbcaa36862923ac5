//! A stable key for a feature window.

/// FNV-1a over the bits of a feature window: a stable key for grouping the
/// augmented copies of one event and for seeding per-event draws.
pub fn hash_window(window: &[f32]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in window {
        for b in x.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01B3);
        }
    }
    h
}
