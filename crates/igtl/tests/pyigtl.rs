//! Conformance with pyigtl 0.3.4, an implementation written by others:
//! messages it packed (`tools/igtl/make_golden.py`) decode here, CRC
//! included, and the same messages encoded here are its bytes exactly
//! (so pyigtl decodes ours as its own).
#![allow(clippy::unwrap_used, clippy::panic)] // test code

use sonoservo_igtl::{Content, DecodeOptions, Header, ScalarType, decode, encode};

fn parse(wire: &[u8]) -> (Header, sonoservo_igtl::Message<'_>) {
    let h = Header::parse(wire, &DecodeOptions::default()).unwrap();
    assert_eq!(wire.len() as u64, 58 + h.body_size);
    let m = decode(&h, &wire[58..]).unwrap();
    (h, m)
}

#[test]
fn transforms_decode_and_encode_as_pyigtl_does() {
    for (wire, version) in [
        (&include_bytes!("data/transform_v1.bin")[..], 1),
        (&include_bytes!("data/transform_v2.bin")[..], 2),
    ] {
        let (h, m) = parse(wire);
        assert_eq!(
            (h.version, h.type_str(), h.device_str()),
            (version, "TRANSFORM", "ProbeToBase")
        );
        // 1000 s and half a second: the fraction in 2^-32.
        assert_eq!(h.timestamp >> 32, 1000);
        assert!(((h.timestamp & 0xffff_ffff) as f64 / 2f64.powi(32) - 0.5).abs() < 1e-9);
        let Content::Transform(t) = m.content else {
            panic!("{:?}", m.content)
        };
        let expected = nalgebra::Matrix4::new(
            0.0, -1.0, 0.0, 10.5, 1.0, 0.0, 0.0, -20.25, 0.0, 0.0, 1.0, 30.0, 0.0, 0.0, 0.0, 1.0,
        );
        assert_eq!(t.to_matrix(), expected);
        let mut ours = Vec::new();
        encode(&mut ours, version, "ProbeToBase", h.timestamp, &m.content).unwrap();
        assert_eq!(ours, wire, "version {version}");
    }
}

#[test]
fn strings_decode_and_encode_as_pyigtl_does() {
    let wire = include_bytes!("data/string_v1.bin");
    let (h, m) = parse(wire);
    let Content::Text(t) = m.content else {
        panic!("{:?}", m.content)
    };
    assert_eq!(t.bytes, b"probe on tissue");
    assert_eq!(t.encoding, 3, "US-ASCII");
    let mut ours = Vec::new();
    encode(&mut ours, 1, h.device_str(), h.timestamp, &m.content).unwrap();
    assert_eq!(&ours[..], &wire[..]);
}

#[test]
fn images_decode_with_their_geometry_and_metadata() {
    let wire = include_bytes!("data/image_v1.bin");
    let (h, m) = parse(wire);
    let Content::Image(img) = m.content else {
        panic!("{:?}", m.content)
    };
    assert_eq!(
        (img.scalar, img.components, img.size),
        (ScalarType::Uint8, 1, [4, 3, 1])
    );
    assert_eq!(img.data, &(0..12).collect::<Vec<u8>>()[..]);
    // Spacing along i and j, and the centre voxel ((4-1)/2, (3-1)/2, 0) at
    // origin + (0.15, 0.2, 0) mm.
    assert_eq!(
        &img.matrix[..9],
        &[0.1, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0]
    );
    for (got, want) in img.matrix[9..].iter().zip([1.15f32, 2.2, 3.0]) {
        assert!((got - want).abs() < 1e-6, "{got} {want}");
    }
    assert!(!img.ras, "pyigtl's default is LPS");
    let mut ours = Vec::new();
    encode(&mut ours, 1, h.device_str(), h.timestamp, &m.content).unwrap();
    assert_eq!(&ours[..], &wire[..]);

    let wire = include_bytes!("data/image_v2_metadata.bin");
    let (h, m) = parse(wire);
    assert_eq!(h.version, 2);
    let Content::Image(img2) = m.content else {
        panic!("{:?}", m.content)
    };
    assert_eq!(img2, img);
    let meta: Vec<_> = m.metadata().collect();
    assert_eq!(meta.len(), 2);
    assert!(meta.contains(&("Probe", 3, &b"L11-5v"[..])), "{meta:?}");
    assert!(meta.contains(&("Depth", 3, &b"60 mm"[..])), "{meta:?}");
}

#[test]
fn a_flipped_bit_anywhere_in_a_pyigtl_body_fails_the_crc() {
    let wire = include_bytes!("data/image_v2_metadata.bin");
    let h = Header::parse(wire, &DecodeOptions::default()).unwrap();
    for i in 58..wire.len() {
        let mut w = wire.to_vec();
        w[i] ^= 0x10;
        assert!(decode(&h, &w[58..]).is_err(), "byte {i}");
    }
}
