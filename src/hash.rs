//! Deterministic hashing: every "random" choice in igloo (frame rotation, ring start angles,
//! strand subsampling) comes from hashing stable ids, so results do not depend on threads or
//! evaluation order.

/// A 32-bit integer finaliser with good avalanche (lowbias32, C. Wellons).
#[inline]
pub fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x21f0_aaad);
    x ^= x >> 15;
    x = x.wrapping_mul(0x735a_2d97);
    x ^= x >> 15;
    x
}

/// Hash of two words.
#[inline]
pub fn hash2(a: u32, b: u32) -> u32 {
    hash(a ^ hash(b.wrapping_add(0x9e37_79b9)))
}

/// Hash of a point's coordinates (their bit patterns) and a seed.
#[inline]
pub fn hash_point(p: glam::Vec3, seed: u32) -> u32 {
    hash2(
        hash2(hash2(seed, p.x.to_bits()), p.y.to_bits()),
        p.z.to_bits(),
    )
}

/// Map a hash to `[0, 1)` with 24 bits.
#[inline]
pub fn unit_float(h: u32) -> f32 {
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}
