//! Where a [`super::Cache`] keeps its records: keys packed into two words, each record's values
//! encoded into bytes and appended to its shard's arena, and the memory both take counted
//! against the budget.
//!
//! A record's values are codes rounded up or down at random (by a hash), with the odds that
//! keep each value in expectation: many equal values (the bins open to one sky) do not all
//! round one way, and sums over many keep their value. Light relative to a record's brightest
//! bin takes 8 bits on a cube-root scale ([`CUBE`]), visibility 8 bits on a logarithmic one
//! ([`LOG`]), ratios in `[0, 1]` 4 bits in steps of 1/15.

use hashbrown::HashTable;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{LazyLock, RwLock};

/// A record's key: its kind (in the second word's top two bits), its spacing's level, and
/// where it lies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(super) struct Key(u64, u64);

const LATTICE: u64 = 1 << 62;
const ALONG: u64 = 2 << 62;
const SURFACE: u64 = 3 << 62;

/// A level as 8 bits (levels lie within `i8`).
fn level_bits(level: i32) -> u64 {
    level as i8 as u8 as u64
}

impl Key {
    /// The strand record at lattice `vertex` (each coordinate within `±2^21`).
    pub(super) fn lattice(level: i32, vertex: [i32; 3]) -> Key {
        let [x, y, z] = vertex.map(|c| c as u32 as u64);
        Key(x | y << 32, LATTICE | level_bits(level) << 32 | z)
    }

    /// The strand record `step` along `strand`.
    pub(super) fn along(strand: u32, level: i32, step: u32) -> Key {
        Key(strand as u64 | level_bits(level) << 32, ALONG | step as u64)
    }

    /// The surface record at lattice index `(i, j)` of `triangle`'s `side` (each index at most
    /// `2^17 - 1`).
    pub(super) fn surface(triangle: u64, level: i32, side: bool, i: u32, j: u32) -> Key {
        debug_assert!(i < 1 << 17 && j < 1 << 17);
        let where_ = (i as u64) << 17 | j as u64;
        Key(
            triangle,
            SURFACE | (side as u64) << 42 | level_bits(level) << 34 | where_,
        )
    }

    /// The key's hash: every bit of both words mixed into every bit (splitmix64's finalizer).
    fn hash(&self) -> u64 {
        let mix = |mut z: u64| {
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        mix(self.0 ^ mix(self.1))
    }

    /// The key's shard, from its hash (by a bit mixing of its own: the table takes the hash's
    /// low bits for a bucket and its top bits for a tag).
    fn shard(hash: u64) -> usize {
        (hash.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 58) as usize % SHARDS
    }

    fn to_bytes(self) -> [u8; 16] {
        let mut b = [0; 16];
        b[..8].copy_from_slice(&self.0.to_le_bytes());
        b[8..].copy_from_slice(&self.1.to_le_bytes());
        b
    }
}

const SHARDS: usize = 64;
/// A shard's arena grows by chunks, which never move (a record stays where it was written):
/// each new one as large as the arena so far, from `MIN_CHUNK` up to `MAX_CHUNK` bytes (or a
/// record's length, where longer), so that what a shard's last chunk leaves unused is at most
/// about half a small arena and `MAX_CHUNK` of a large one.
const MIN_CHUNK: usize = 1 << 10;
const MAX_CHUNK: usize = 1 << 16;
/// Before a record's bytes in its chunk: its key (16 bytes) and its length (2).
const PREFIX: usize = 18;

/// A shard: its records in an arena, each after its key and length, and a table of where
/// each lies (`chunk << 16 | offset`, each chunk holding records at offsets below `2^16`),
/// which finds a key by the key beside the record: 4 bytes a record in the table.
#[derive(Default)]
struct Shard {
    table: HashTable<u32>,
    chunks: Vec<Vec<u8>>,
}

impl Shard {
    /// The bytes of the record at `place`.
    fn bytes(&self, place: u32) -> &[u8] {
        let (chunk, at) = locate(&self.chunks, place);
        let len = u16::from_le_bytes([chunk[at + 16], chunk[at + 17]]) as usize;
        &chunk[at + PREFIX..at + PREFIX + len]
    }

    /// Where `key`'s record lies, if it is kept.
    fn find(&self, key: &Key, hash: u64) -> Option<u32> {
        let found = self.table.find(hash, |&p| key_in(&self.chunks, p) == *key);
        found.copied()
    }
}

/// The chunk of `place`, and where in it the record's key starts.
fn locate(chunks: &[Vec<u8>], place: u32) -> (&[u8], usize) {
    (&chunks[(place >> 16) as usize], (place & 0xFFFF) as usize)
}

/// The key of the record at `place`.
fn key_in(chunks: &[Vec<u8>], place: u32) -> Key {
    let (chunk, at) = locate(chunks, place);
    let word = |i: usize| u64::from_le_bytes(chunk[i..i + 8].try_into().expect("8 bytes"));
    Key(word(at), word(at + 8))
}

/// The kept records, sharded by key; `Sync`.
pub(super) struct Store {
    shards: Vec<RwLock<Shard>>,
    max_bytes: usize,
    bytes: AtomicUsize,
    records: AtomicUsize,
}

impl Store {
    pub(super) fn new(max_bytes: usize) -> Store {
        Store {
            shards: (0..SHARDS).map(|_| RwLock::default()).collect(),
            max_bytes,
            bytes: AtomicUsize::new(0),
            records: AtomicUsize::new(0),
        }
    }

    /// Records kept, and the bytes their arenas and tables hold.
    pub(super) fn size(&self) -> (usize, usize) {
        (
            self.records.load(Ordering::Relaxed),
            self.bytes.load(Ordering::Relaxed),
        )
    }

    /// Appends the bytes of `key`'s record to `out`, if it is kept.
    pub(super) fn read(&self, key: &Key, out: &mut Vec<u8>) -> bool {
        let hash = key.hash();
        let shard = self.shards[Key::shard(hash)]
            .read()
            .unwrap_or_else(|e| e.into_inner());
        let Some(place) = shard.find(key, hash) else {
            return false;
        };
        out.extend_from_slice(shard.bytes(place));
        true
    }

    /// Keeps `bytes` as `key`'s record unless that would take the memory past the budget (or
    /// it is longer than `u16::MAX`, or its shard holds `2^16` chunks); returns whether it is
    /// kept (or was already, by another thread: the same bytes).
    pub(super) fn keep(&self, key: Key, bytes: &[u8]) -> bool {
        let Ok(length) = u16::try_from(bytes.len()) else {
            return false;
        };
        let hash = key.hash();
        let mut shard = self.shards[Key::shard(hash)]
            .write()
            .unwrap_or_else(|e| e.into_inner());
        let shard = &mut *shard;
        if shard.find(&key, hash).is_some() {
            return true;
        }
        let n = PREFIX + bytes.len();
        // A record starts below `2^16` in its chunk.
        let room = shard
            .chunks
            .last()
            .is_some_and(|c| c.capacity() - c.len() >= n && c.len() < 1 << 16);
        let chunk = match room {
            true => 0,
            false if shard.chunks.len() >= 1 << 16 => return false,
            false => {
                let arena: usize = shard.chunks.iter().map(Vec::capacity).sum();
                arena.clamp(MIN_CHUNK, MAX_CHUNK).max(n)
            }
        };
        // A full table about doubles.
        let before = shard.table.allocation_size();
        let full = shard.table.len() == shard.table.capacity();
        let grown = if full { before + 64 } else { 0 };
        let wanted = chunk + grown;
        if self.bytes.fetch_add(wanted, Ordering::Relaxed) + wanted > self.max_bytes {
            self.bytes.fetch_sub(wanted, Ordering::Relaxed);
            return false;
        }
        if !room {
            shard.chunks.push(Vec::with_capacity(chunk));
        }
        let index = shard.chunks.len() - 1;
        let last = &mut shard.chunks[index];
        let place = (index as u32) << 16 | last.len() as u32;
        last.extend_from_slice(&key.to_bytes());
        last.extend_from_slice(&length.to_le_bytes());
        last.extend_from_slice(bytes);
        let Shard { table, chunks, .. } = shard;
        table.insert_unique(hash, place, |&p| key_in(chunks, p).hash());
        // What the table took, in place of the estimate.
        let took = table.allocation_size() - before;
        self.bytes.fetch_add(took, Ordering::Relaxed);
        self.bytes.fetch_sub(grown, Ordering::Relaxed);
        self.records.fetch_add(1, Ordering::Relaxed);
        true
    }
}

/// 8-bit codes of values in `[0, 1]`, each code's value from a table.
pub(super) struct Codes {
    values: [f32; 256],
    /// The (fractional) code of a value in `(0, 1)`, the inverse of `values`.
    inverse: fn(f32) -> f32,
}

/// Steps an octave of [`LOG`].
const STEPS: f32 = 16.0;

/// Logarithmic codes: 0 for code 0, `2^((q - 255) / 16)` for code `q` (steps of 4.4%, down to
/// `2^-15.9`). For visibility, whose powers the light between fibers takes.
pub(super) static LOG: LazyLock<Codes> = LazyLock::new(|| {
    Codes::new(
        |q| match q {
            0 => 0.0,
            q => ((q as f32 - 255.0) / STEPS).exp2(),
        },
        |t| 255.0 + STEPS * t.log2(),
    )
});

/// Codes on a cube-root scale: `(q / 255)³` for code `q` (steps of 1.2% of a value near 1, 2.6%
/// near 0.1, 12% near 0.001, down to `6·10^-8`). For light relative to a record's brightest
/// bin: the finest where a bin's light counts most.
pub(super) static CUBE: LazyLock<Codes> =
    LazyLock::new(|| Codes::new(|q| (q as f32 / 255.0).powi(3), |t| 255.0 * t.cbrt()));

impl Codes {
    fn new(value: impl Fn(u8) -> f32, inverse: fn(f32) -> f32) -> Codes {
        Codes {
            values: std::array::from_fn(|q| value(q as u8)),
            inverse,
        }
    }

    /// The value of code `q`.
    pub(super) fn value(&self, q: u8) -> f32 {
        self.values[q as usize]
    }

    /// A code of `t` (clamped to `[0, 1]`): one of the two around it, the upper with the odds
    /// `u` (in `[0, 1)`) must fall below for the code's value to be `t` in expectation.
    pub(super) fn code(&self, t: f32, u: f32) -> u8 {
        if !(t > 0.0) {
            return 0;
        }
        if t >= 1.0 {
            return 255;
        }
        // The inverse in floating point may land a code off: step to the pair around `t`.
        let mut lo = ((self.inverse)(t).floor() as usize).min(254);
        while lo > 0 && self.values[lo] > t {
            lo -= 1;
        }
        while lo < 254 && self.values[lo + 1] <= t {
            lo += 1;
        }
        let (a, b) = (self.values[lo], self.values[lo + 1]);
        (lo + usize::from(u < (t - a) / (b - a))) as u8
    }
}

/// A 4-bit code of `t` in `[0, 1]` (clamped), in steps of 1/15: one of the two around it, the
/// upper with the odds `u` must fall below for the code's value to be `t` in expectation.
pub(super) fn nibble_code(t: f32, u: f32) -> u8 {
    let x = t.clamp(0.0, 1.0) * 15.0;
    let lo = x.floor().min(14.0);
    (lo as u8 + u8::from(u < x - lo)).min(15)
}

/// The value of 4-bit code `q`.
pub(super) fn nibble_value(q: u8) -> f32 {
    q as f32 * (1.0 / 15.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_keep_their_value_in_expectation() {
        // Each code one of the two around its value, within a step of it.
        let log_step: fn(f32) -> f32 = |_| 0.045;
        let cube_step: fn(f32) -> f32 = |t| 3.1 / (255.0 * t.cbrt());
        for (codes, step) in [(&*LOG, log_step), (&*CUBE, cube_step)] {
            for i in 1..2_000 {
                let t = (i as f32 / 2_000.0).powi(3);
                let n = 256;
                let mut sum = 0.0;
                for k in 0..n {
                    let v = codes.value(codes.code(t, (k as f32 + 0.5) / n as f32));
                    assert!((v - t).abs() <= step(t) * t + 2e-5, "{t}: {v}");
                    sum += v;
                }
                let mean = sum / n as f32;
                assert!((mean - t).abs() <= 1e-3 * t + 1e-7, "{t}: {mean}");
            }
            let edges = [
                codes.code(0.0, 0.5),
                codes.code(f32::NAN, 0.5),
                codes.code(2.0, 0.5),
            ];
            assert_eq!(edges, [0, 0, 255]);
            assert_eq!((codes.value(0), codes.value(255)), (0.0, 1.0));
        }
    }

    #[test]
    fn nibble_codes_keep_their_value_in_expectation() {
        for i in 0..=300 {
            let t = i as f32 / 300.0;
            let n = 512;
            let codes = (0..n).map(|k| nibble_code(t, (k as f32 + 0.5) / n as f32));
            let mean = codes.map(nibble_value).sum::<f32>() / n as f32;
            assert!((mean - t).abs() <= 2e-3, "{t}: {mean}");
        }
        assert_eq!(
            [
                nibble_code(0.0, 0.0),
                nibble_code(1.0, 0.999),
                nibble_code(2.0, 0.0)
            ],
            [0, 15, 15]
        );
    }

    #[test]
    fn keys_of_different_kinds_differ() {
        let keys = [
            Key::lattice(-3, [1, -2, 3]),
            Key::lattice(-3, [1, -2, 4]),
            Key::lattice(-4, [1, -2, 3]),
            Key::along(1, -3, 2),
            Key::along(1, -3, 3),
            Key::along(2, -3, 2),
            Key::along(1, -4, 2),
            Key::surface(1, -3, false, 2, 3),
            Key::surface(1, -3, true, 2, 3),
            Key::surface(1, -3, false, 3, 2),
            Key::surface(1, -4, false, 2, 3),
            Key::surface(u64::MAX, -3, false, (1 << 17) - 1, 0),
        ];
        for (i, a) in keys.iter().enumerate() {
            for b in &keys[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn a_store_keeps_within_its_budget() {
        let s = Store::new(4 * MIN_CHUNK);
        let bytes = vec![7u8; 1000];
        let mut kept = 0;
        for i in 0..100 {
            if s.keep(Key::along(0, 0, i), &bytes) {
                kept += 1;
            }
        }
        let (records, used) = s.size();
        assert!(kept > 0 && kept < 100 && records == kept && used <= 4 * MIN_CHUNK);
        let mut out = Vec::new();
        assert!(s.read(&Key::along(0, 0, 0), &mut out) && out == bytes);
        assert!(!s.read(&Key::along(0, 0, 99), &mut out));
        let none = Store::new(0);
        assert!(!none.keep(Key::along(0, 0, 0), &bytes) && none.size() == (0, 0));
    }
}
