//! The bodies of TRANSFORM, IMAGE, STATUS, STRING and NDARRAY: big-endian
//! numbers; pixels and array data are borrowed, never copied.

use nalgebra::Matrix4;

use crate::{Content, IgtlError, be_u16, be_u32};

fn malformed(kind: &'static str, reason: &'static str) -> IgtlError {
    IgtlError::Malformed { kind, reason }
}

fn be_f32(b: &[u8], at: usize) -> f32 {
    f32::from_bits(be_u32(b, at))
}

/// TRANSFORM: the upper 3 × 4 of a homogeneous matrix, column by column
/// (R11 R21 R31 R12 … R33 TX TY TZ), as float32. The translation is in
/// the peer's unit (millimetres for PLUS and 3D Slicer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// The 12 values in wire order.
    pub matrix: [f32; 12],
}

impl Transform {
    pub(crate) fn parse(c: &[u8]) -> Result<Self, IgtlError> {
        if c.len() != 48 {
            return Err(malformed("TRANSFORM", "not 48 bytes"));
        }
        Ok(Self {
            matrix: std::array::from_fn(|i| be_f32(c, 4 * i)),
        })
    }

    /// The homogeneous matrix.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let m = self.matrix.map(f64::from);
        Matrix4::new(
            m[0], m[3], m[6], m[9], m[1], m[4], m[7], m[10], m[2], m[5], m[8], m[11], 0.0, 0.0,
            0.0, 1.0,
        )
    }

    /// From a homogeneous matrix (its last row ignored), as float32.
    pub fn from_matrix(m: &Matrix4<f64>) -> Self {
        Self {
            matrix: std::array::from_fn(|i| m[(i % 3, i / 3)] as f32),
        }
    }
}

/// The scalar types of IMAGE and NDARRAY (the protocol's codes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarType {
    /// 2.
    Int8,
    /// 3.
    Uint8,
    /// 4.
    Int16,
    /// 5.
    Uint16,
    /// 6.
    Int32,
    /// 7.
    Uint32,
    /// 10.
    Float32,
    /// 11.
    Float64,
}

impl ScalarType {
    fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            2 => Self::Int8,
            3 => Self::Uint8,
            4 => Self::Int16,
            5 => Self::Uint16,
            6 => Self::Int32,
            7 => Self::Uint32,
            10 => Self::Float32,
            11 => Self::Float64,
            _ => return None,
        })
    }

    /// The protocol's code.
    pub fn code(self) -> u8 {
        match self {
            Self::Int8 => 2,
            Self::Uint8 => 3,
            Self::Int16 => 4,
            Self::Uint16 => 5,
            Self::Int32 => 6,
            Self::Uint32 => 7,
            Self::Float32 => 10,
            Self::Float64 => 11,
        }
    }

    /// Bytes per value.
    pub fn size(self) -> usize {
        match self {
            Self::Int8 | Self::Uint8 => 1,
            Self::Int16 | Self::Uint16 => 2,
            Self::Int32 | Self::Uint32 | Self::Float32 => 4,
            Self::Float64 => 8,
        }
    }
}

/// IMAGE (image header version 1): the voxels borrowed from the body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Image<'a> {
    /// Components per voxel.
    pub components: u8,
    /// The scalar type.
    pub scalar: ScalarType,
    /// Whether the voxel data are big-endian (else little-endian).
    pub big_endian: bool,
    /// RAS (true) or LPS (false) world coordinates.
    pub ras: bool,
    /// Voxels along i (columns), j (rows), k (slices).
    pub size: [u16; 3],
    /// The i, j and k axes scaled by the spacing (`t`, `s`, `n`), then the
    /// world position of the image's centre voxel (`p`), 12 floats.
    pub matrix: [f32; 12],
    /// Sub-volume's first index.
    pub offset: [u16; 3],
    /// Sub-volume's size (the voxels sent).
    pub subvolume: [u16; 3],
    /// The sub-volume's voxels, i fastest.
    pub data: &'a [u8],
}

const IMAGE_HEADER: usize = 72;

impl<'a> Image<'a> {
    pub(crate) fn parse(c: &'a [u8]) -> Result<Self, IgtlError> {
        if c.len() < IMAGE_HEADER {
            return Err(malformed("IMAGE", "shorter than its 72-byte header"));
        }
        if be_u16(c, 0) != 1 {
            return Err(malformed("IMAGE", "image header version is not 1"));
        }
        let scalar =
            ScalarType::from_code(c[3]).ok_or(malformed("IMAGE", "unknown scalar type"))?;
        let u3 = |at: usize| [be_u16(c, at), be_u16(c, at + 2), be_u16(c, at + 4)];
        let img = Image {
            components: c[2],
            scalar,
            big_endian: c[4] == 1,
            ras: c[5] == 1,
            size: u3(6),
            matrix: std::array::from_fn(|i| be_f32(c, 12 + 4 * i)),
            offset: u3(60),
            subvolume: u3(66),
            data: &c[IMAGE_HEADER..],
        };
        if img.byte_len() != img.data.len() as u64 {
            return Err(malformed(
                "IMAGE",
                "pixel bytes do not match the size and type",
            ));
        }
        if (0..3).any(|a| img.offset[a] as usize + img.subvolume[a] as usize > img.size[a] as usize)
        {
            return Err(malformed("IMAGE", "sub-volume outside the image"));
        }
        Ok(img)
    }

    /// The sub-volume's bytes (in u64: at most 2⁴⁸ voxels × 255 × 8).
    fn byte_len(&self) -> u64 {
        let voxels: u64 = self.subvolume.iter().map(|&v| u64::from(v)).product();
        voxels * u64::from(self.components) * self.scalar.size() as u64
    }

    fn write(&self, out: &mut Vec<u8>) -> Result<(), IgtlError> {
        if self.byte_len() != self.data.len() as u64 {
            return Err(malformed(
                "IMAGE",
                "pixel bytes do not match the size and type",
            ));
        }
        out.extend_from_slice(&1u16.to_be_bytes());
        out.extend_from_slice(&[
            self.components,
            self.scalar.code(),
            if self.big_endian { 1 } else { 2 },
            if self.ras { 1 } else { 2 },
        ]);
        for v in self.size {
            out.extend_from_slice(&v.to_be_bytes());
        }
        for v in self.matrix {
            out.extend_from_slice(&v.to_be_bytes());
        }
        for v in self.offset.iter().chain(&self.subvolume) {
            out.extend_from_slice(&v.to_be_bytes());
        }
        out.extend_from_slice(self.data);
        Ok(())
    }
}

/// STATUS: a code (1 OK … 19 not ready), a sub-code, an error name of at
/// most 20 bytes and a message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status<'a> {
    /// The status code.
    pub code: u16,
    /// The device's sub-code.
    pub subcode: i64,
    /// The error name, NUL-padded to 20 bytes on the wire.
    pub name: &'a str,
    /// The message (NUL-terminated on the wire).
    pub message: &'a str,
}

impl<'a> Status<'a> {
    pub(crate) fn parse(c: &'a [u8]) -> Result<Self, IgtlError> {
        if c.len() < 30 {
            return Err(malformed("STATUS", "shorter than 30 bytes"));
        }
        let text = |b: &'a [u8]| {
            let end = b.iter().position(|&x| x == 0).unwrap_or(b.len());
            std::str::from_utf8(&b[..end]).map_err(|_| malformed("STATUS", "text is not UTF-8"))
        };
        let mut sub = [0u8; 8];
        sub.copy_from_slice(&c[2..10]);
        Ok(Self {
            code: be_u16(c, 0),
            subcode: i64::from_be_bytes(sub),
            name: text(&c[10..30])?,
            message: text(&c[30..])?,
        })
    }

    fn write(&self, out: &mut Vec<u8>) -> Result<(), IgtlError> {
        if self.name.len() > 20 {
            return Err(IgtlError::NameTooLong {
                what: "status name",
                len: self.name.len(),
                max: 20,
            });
        }
        out.extend_from_slice(&self.code.to_be_bytes());
        out.extend_from_slice(&self.subcode.to_be_bytes());
        let mut name = [0u8; 20];
        name[..self.name.len()].copy_from_slice(self.name.as_bytes());
        out.extend_from_slice(&name);
        out.extend_from_slice(self.message.as_bytes());
        out.push(0);
        Ok(())
    }
}

/// STRING: a MIBenum encoding (3 US-ASCII, 106 UTF-8) and the bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Text<'a> {
    /// The encoding.
    pub encoding: u16,
    /// The string's bytes.
    pub bytes: &'a [u8],
}

impl<'a> Text<'a> {
    pub(crate) fn parse(c: &'a [u8]) -> Result<Self, IgtlError> {
        if c.len() < 4 || c.len() != 4 + be_u16(c, 2) as usize {
            return Err(malformed("STRING", "length field does not match the body"));
        }
        Ok(Self {
            encoding: be_u16(c, 0),
            bytes: &c[4..],
        })
    }

    fn write(&self, out: &mut Vec<u8>) -> Result<(), IgtlError> {
        let len = u16::try_from(self.bytes.len())
            .map_err(|_| malformed("STRING", "longer than 65535 bytes"))?;
        out.extend_from_slice(&self.encoding.to_be_bytes());
        out.extend_from_slice(&len.to_be_bytes());
        out.extend_from_slice(self.bytes);
        Ok(())
    }
}

/// NDARRAY: a scalar type, the sizes of up to 255 dimensions, and the data
/// (big-endian), borrowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NdArray<'a> {
    /// The scalar type.
    pub scalar: ScalarType,
    /// The sizes, big-endian u16 each (2 bytes per dimension).
    pub sizes: &'a [u8],
    /// The values, big-endian.
    pub data: &'a [u8],
}

impl<'a> NdArray<'a> {
    pub(crate) fn parse(c: &'a [u8]) -> Result<Self, IgtlError> {
        if c.len() < 2 {
            return Err(malformed("NDARRAY", "shorter than 2 bytes"));
        }
        let scalar =
            ScalarType::from_code(c[0]).ok_or(malformed("NDARRAY", "unknown scalar type"))?;
        let dims = c[1] as usize;
        let sizes = c
            .get(2..2 + 2 * dims)
            .ok_or(malformed("NDARRAY", "shorter than its sizes"))?;
        let a = NdArray {
            scalar,
            sizes,
            data: &c[2 + 2 * dims..],
        };
        if a.byte_len() != Some(a.data.len()) {
            return Err(malformed(
                "NDARRAY",
                "data bytes do not match the sizes and type",
            ));
        }
        Ok(a)
    }

    /// The values' bytes the sizes call for (None if that overflows: 255
    /// dimensions of 65535 do).
    fn byte_len(&self) -> Option<usize> {
        self.sizes
            .chunks_exact(2)
            .try_fold(self.scalar.size(), |n, s| {
                n.checked_mul(u16::from_be_bytes([s[0], s[1]]) as usize)
            })
    }

    /// The number of values.
    pub fn len(&self) -> usize {
        self.data.len() / self.scalar.size()
    }

    /// Whether it holds no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` as f64, for float64 arrays.
    pub fn f64_at(&self, i: usize) -> Option<f64> {
        let b = self.data.get(8 * i..8 * i + 8)?;
        (self.scalar == ScalarType::Float64).then(|| {
            let mut x = [0u8; 8];
            x.copy_from_slice(b);
            f64::from_be_bytes(x)
        })
    }

    fn write(&self, out: &mut Vec<u8>) -> Result<(), IgtlError> {
        if !self.sizes.len().is_multiple_of(2) || self.sizes.len() > 2 * 255 {
            return Err(malformed("NDARRAY", "sizes are not 1 to 255 u16 values"));
        }
        if self.byte_len() != Some(self.data.len()) {
            return Err(malformed(
                "NDARRAY",
                "data bytes do not match the sizes and type",
            ));
        }
        out.push(self.scalar.code());
        out.push((self.sizes.len() / 2) as u8);
        out.extend_from_slice(self.sizes);
        out.extend_from_slice(self.data);
        Ok(())
    }
}

/// Appends `content`'s bytes.
pub(crate) fn write(content: &Content<'_>, out: &mut Vec<u8>) -> Result<(), IgtlError> {
    match content {
        Content::Transform(t) => {
            for v in t.matrix {
                out.extend_from_slice(&v.to_be_bytes());
            }
            Ok(())
        }
        Content::Image(i) => i.write(out),
        Content::Status(s) => s.write(out),
        Content::Text(t) => t.write(out),
        Content::NdArray(a) => a.write(out),
        Content::Other(_) => Err(malformed(
            "other",
            "a message of unknown type cannot be encoded",
        )),
    }
}
