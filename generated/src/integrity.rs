// Copied from mpc-core/src/integrity.rs by the generator; do not edit (edit that file and regenerate).
//! Integrity of the constant tables: a CRC-32 over the bytes of every emitted table.
//!
//! The generator computes the CRC of the tables it writes and emits it as
//! `CONSTANTS_CRC32` next to `constants_crc32()`, which recomputes it from the tables as
//! they are in flash. Firmware calls `constants_intact()` at boot (or periodically): a
//! flipped bit in a table (flash wear, a bad image, a stray write through a debugger) makes
//! the two differ, and the controller should then not be run.
//!
//! The CRC is CRC-32/ISO-HDLC (the one of Ethernet, zlib and PNG: reflected polynomial
//! 0xEDB88320, initial value and final xor 0xFFFFFFFF; check value 0xCBF43926 for the
//! ASCII bytes `123456789`), computed four bits at a time from a 16-entry table (64 bytes
//! of flash, about ten instructions per byte on the Cortex-M4F). Each value enters as its
//! IEEE-754 bit pattern, little-endian (`f32`: 4 bytes, `f64`: 8 bytes); an index (`usize`,
//! `u32`) as a `u32`, little-endian, so that the CRC does not depend on the target's pointer width.
//!
//! A CRC detects every error of up to three flipped bits in a message of this size and every
//! burst of up to 32 bits; it is not a cryptographic check (it does not detect a deliberate
//! change).

/// CRC-32 remainders of the 16 four-bit values (reflected polynomial 0xEDB88320).
const NIBBLE_TABLE: [u32; 16] = nibble_table();

const fn nibble_table() -> [u32; 16] {
    let mut table = [0u32; 16];
    let mut i = 0;
    while i < 16 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 4 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

/// A running CRC-32/ISO-HDLC.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crc32 {
    state: u32,
}

impl Default for Crc32 {
    fn default() -> Self {
        Self::new()
    }
}

impl Crc32 {
    /// The CRC of no bytes so far.
    pub const fn new() -> Self {
        Self { state: 0xFFFF_FFFF }
    }

    /// Feed bytes. (Not inlined, like [`Self::update`]: one copy of the loop in flash,
    /// not one per table.)
    #[inline(never)]
    pub fn update_bytes(&mut self, bytes: &[u8]) {
        let mut c = self.state;
        for &b in bytes {
            c ^= u32::from(b);
            c = (c >> 4) ^ NIBBLE_TABLE[(c & 0xF) as usize];
            c = (c >> 4) ^ NIBBLE_TABLE[(c & 0xF) as usize];
        }
        self.state = c;
    }

    /// Feed values, each as its little-endian bytes (see [`TableValue`]).
    #[inline(never)]
    pub fn update<T: TableValue>(&mut self, values: &[T]) {
        for v in values {
            v.feed(self);
        }
    }

    /// The CRC of everything fed.
    pub const fn finish(&self) -> u32 {
        self.state ^ 0xFFFF_FFFF
    }
}

/// A value of an emitted table, fed to the CRC as fixed little-endian bytes.
pub trait TableValue {
    /// Feed this value's bytes.
    fn feed(&self, crc: &mut Crc32);
}

impl TableValue for f32 {
    fn feed(&self, crc: &mut Crc32) {
        crc.update_bytes(&self.to_bits().to_le_bytes());
    }
}

impl TableValue for f64 {
    fn feed(&self, crc: &mut Crc32) {
        crc.update_bytes(&self.to_bits().to_le_bytes());
    }
}

impl TableValue for u32 {
    fn feed(&self, crc: &mut Crc32) {
        crc.update_bytes(&self.to_le_bytes());
    }
}

/// An index, as a `u32` (indices of emitted tables are far below 2³²; a larger one is fed
/// as `u32::MAX`, so it cannot alias a smaller one silently).
impl TableValue for usize {
    fn feed(&self, crc: &mut Crc32) {
        let v = u32::try_from(*self).unwrap_or(u32::MAX);
        crc.update_bytes(&v.to_le_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crc(bytes: &[u8]) -> u32 {
        let mut c = Crc32::new();
        c.update_bytes(bytes);
        c.finish()
    }

    /// The catalogue's check value of CRC-32/ISO-HDLC, and the CRC of no bytes.
    #[test]
    fn check_value_of_the_catalogue() {
        assert_eq!(crc(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc(b""), 0);
        // zlib's crc32 of "The quick brown fox jumps over the lazy dog".
        assert_eq!(
            crc(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
    }

    /// Feeding in pieces is feeding at once.
    #[test]
    fn pieces_are_the_whole() {
        let data: [u8; 9] = *b"123456789";
        let mut c = Crc32::new();
        c.update_bytes(&data[..4]);
        c.update_bytes(&data[4..]);
        assert_eq!(c.finish(), 0xCBF4_3926);
    }

    /// Values enter as their little-endian IEEE bits.
    #[test]
    fn values_are_their_bytes() {
        let xs = [1.5f64, -0.0, 3.25e-300];
        let mut a = Crc32::new();
        a.update(&xs);
        let mut b = Crc32::new();
        for x in xs {
            b.update_bytes(&x.to_bits().to_le_bytes());
        }
        assert_eq!(a.finish(), b.finish());
        let ys = [1.5f32, -2.0];
        let mut c = Crc32::new();
        c.update(&ys);
        assert_eq!(c.finish(), crc(&[0, 0, 0xC0, 0x3F, 0, 0, 0, 0xC0]));
        let is = [3usize, 70000];
        let mut d = Crc32::new();
        d.update(&is);
        assert_eq!(d.finish(), crc(&[3, 0, 0, 0, 0x70, 0x11, 0x01, 0]));
    }

    /// Every single flipped bit of a table changes the CRC, and so does -0.0 for 0.0.
    #[test]
    fn a_flipped_bit_is_detected() {
        let table: [f32; 16] = core::array::from_fn(|i| i as f32 * 0.37 - 2.0);
        let mut c = Crc32::new();
        c.update(&table);
        let good = c.finish();
        for i in 0..16 {
            for bit in 0..32 {
                let mut bad = table;
                bad[i] = f32::from_bits(bad[i].to_bits() ^ (1 << bit));
                let mut c = Crc32::new();
                c.update(&bad);
                assert_ne!(c.finish(), good, "bit {bit} of value {i}");
            }
        }
        let mut z = Crc32::new();
        z.update(&[0.0f64]);
        let mut nz = Crc32::new();
        nz.update(&[-0.0f64]);
        assert_ne!(z.finish(), nz.finish());
    }
}
