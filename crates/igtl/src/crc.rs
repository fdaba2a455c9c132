//! CRC-64 ECMA-182, as OpenIGTLink computes it: polynomial
//! 0x42F0E1EBA9EA3693, initial value 0, no reflection, no final XOR.

const POLY: u64 = 0x42F0_E1EB_A9EA_3693;

/// The table of the byte-wise algorithm, made at compile time.
const TABLE: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u64) << 56;
        let mut k = 0;
        while k < 8 {
            c = if c & (1 << 63) != 0 {
                (c << 1) ^ POLY
            } else {
                c << 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// Tables of the slicing-by-8 algorithm: `SLICES[k][b]` is the CRC of
/// byte `b` followed by `k` zero bytes (eight bytes a step, a few times the
/// byte-wise speed: a 576 × 768 frame is checked in about a tenth of a
/// millisecond).
const SLICES: [[u64; 256]; 8] = {
    let mut t = [[0u64; 256]; 8];
    t[0] = TABLE;
    let mut k = 1;
    while k < 8 {
        let mut i = 0;
        while i < 256 {
            let prev = t[k - 1][i];
            t[k][i] = (prev << 8) ^ TABLE[(prev >> 56) as usize];
            i += 1;
        }
        k += 1;
    }
    t
};

/// The CRC-64 of `data`.
pub fn crc64(data: &[u8]) -> u64 {
    let mut c = Crc64::new();
    c.update(data);
    c.value()
}

/// A CRC-64 computed piece by piece, as a body arrives: the CRC of the
/// pieces' concatenation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Crc64(u64);

impl Crc64 {
    /// The CRC of nothing.
    pub fn new() -> Self {
        Self(0)
    }

    /// Appends `data`.
    pub fn update(&mut self, data: &[u8]) {
        let mut crc = self.0;
        let mut chunks = data.chunks_exact(8);
        for c in &mut chunks {
            let mut w = [0u8; 8];
            w.copy_from_slice(c);
            let x = crc ^ u64::from_be_bytes(w);
            crc = (0..8).fold(0, |acc, k| {
                acc ^ SLICES[7 - k][((x >> (56 - 8 * k)) & 0xff) as usize]
            });
        }
        for &b in chunks.remainder() {
            crc = TABLE[((crc >> 56) as u8 ^ b) as usize] ^ (crc << 8);
        }
        self.0 = crc;
    }

    /// The CRC so far.
    pub fn value(&self) -> u64 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_check_value_of_crc_64_ecma_182() {
        // The catalogue's check value for "123456789" (CRC-64/ECMA-182).
        assert_eq!(super::crc64(b"123456789"), 0x6C40_DF5F_0B49_7347);
        assert_eq!(super::crc64(b""), 0);
    }

    #[test]
    fn slices_and_pieces_agree_with_the_byte_wise_algorithm() {
        let bytewise = |d: &[u8]| {
            d.iter().fold(0u64, |crc, &b| {
                super::TABLE[((crc >> 56) as u8 ^ b) as usize] ^ (crc << 8)
            })
        };
        let data: Vec<u8> = (0..1000u64)
            .map(|i| ((i * 2_654_435_761) >> 13) as u8)
            .collect();
        for n in [0, 1, 7, 8, 9, 63, 64, 999, 1000] {
            assert_eq!(super::crc64(&data[..n]), bytewise(&data[..n]), "{n} bytes");
        }
        for cut in [0, 3, 8, 500, 997] {
            let mut c = super::Crc64::new();
            c.update(&data[..cut]);
            c.update(&data[cut..]);
            assert_eq!(c.value(), bytewise(&data), "cut at {cut}");
        }
    }
}
