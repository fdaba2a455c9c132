use super::*;
use proptest::prelude::*;

fn roundtrip(version: u16, content: Content<'_>) {
    let mut wire = Vec::new();
    encode(&mut wire, version, "Dev", 7 << 32, &content).unwrap();
    let h = Header::parse(&wire, &DecodeOptions::default()).unwrap();
    assert_eq!(h.device_str(), "Dev");
    let m = decode(&h, &wire[HEADER_SIZE..]).unwrap();
    assert_eq!(m.content, content);
}

#[test]
fn every_body_round_trips_in_both_header_versions() {
    let pixels: Vec<u8> = (0..24).collect();
    let values: Vec<u8> = [1.5f64, -2.0, 0.25]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    for version in [1, 2] {
        roundtrip(
            version,
            Content::Transform(Transform {
                matrix: std::array::from_fn(|i| i as f32),
            }),
        );
        roundtrip(
            version,
            Content::Image(Image {
                components: 1,
                scalar: ScalarType::Uint16,
                big_endian: true,
                ras: true,
                size: [4, 3, 1],
                matrix: [0.1, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 3.0],
                offset: [0, 0, 0],
                subvolume: [4, 3, 1],
                data: &pixels,
            }),
        );
        roundtrip(
            version,
            Content::Status(Status {
                code: 1,
                subcode: -5,
                name: "OK",
                message: "probe stopped",
            }),
        );
        roundtrip(
            version,
            Content::Text(Text {
                encoding: 3,
                bytes: b"hello",
            }),
        );
        let sizes = 3u16.to_be_bytes();
        let a = NdArray {
            scalar: ScalarType::Float64,
            sizes: &sizes,
            data: &values,
        };
        assert_eq!((a.len(), a.f64_at(1)), (3, Some(-2.0)));
        roundtrip(version, Content::NdArray(a));
    }
}

#[test]
fn bad_messages_are_refused_with_a_reason() {
    let mut wire = Vec::new();
    encode(
        &mut wire,
        1,
        "Dev",
        0,
        &Content::Text(Text {
            encoding: 3,
            bytes: b"x",
        }),
    )
    .unwrap();
    let opts = DecodeOptions::default();
    // A 4 GB claim, refused before any body is read.
    let mut big = wire.clone();
    big[42..50].copy_from_slice(&(4u64 << 30).to_be_bytes());
    assert!(matches!(
        Header::parse(&big, &opts),
        Err(IgtlError::TooLarge { .. })
    ));
    let mut v = wire.clone();
    v[0..2].copy_from_slice(&3u16.to_be_bytes());
    assert_eq!(Header::parse(&v, &opts), Err(IgtlError::Version(3)));
    assert!(matches!(
        Header::parse(&wire[..57], &opts),
        Err(IgtlError::Short { .. })
    ));
    let h = Header::parse(&wire, &opts).unwrap();
    // Cut in half, and a body of the wrong length for its type.
    assert!(matches!(
        decode(&h, &wire[58..60]),
        Err(IgtlError::Short { .. })
    ));
    let mut bad = wire.clone();
    bad[60..62].copy_from_slice(&9u16.to_be_bytes());
    let crc = crc64(&bad[58..]);
    bad[50..58].copy_from_slice(&crc.to_be_bytes());
    let h = Header::parse(&bad, &opts).unwrap();
    assert!(matches!(
        decode(&h, &bad[58..]),
        Err(IgtlError::Malformed { .. })
    ));
    // 255 dimensions of 65535 values: the size overflows, refused.
    let mut huge = vec![ScalarType::Float64.code(), 255];
    huge.extend(std::iter::repeat_n(0xffu8, 510));
    assert!(matches!(
        NdArray::parse(&huge),
        Err(IgtlError::Malformed { .. })
    ));
    // Names too long for their fields.
    let t = Content::Transform(Transform { matrix: [0.0; 12] });
    assert!(encode(&mut Vec::new(), 1, &"x".repeat(21), 0, &t).is_err());
    assert!(encode(&mut Vec::new(), 3, "Dev", 0, &t).is_err());
}

#[test]
fn encoding_into_a_kept_buffer_does_not_reallocate() {
    let t = Content::Transform(Transform { matrix: [1.0; 12] });
    let mut wire = Vec::with_capacity(256);
    let before = wire.as_ptr();
    for _ in 0..100 {
        encode(&mut wire, 2, "ProbeToBaseCommand", 0, &t).unwrap();
    }
    assert_eq!(wire.as_ptr(), before);
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_061_015),
        ..ProptestConfig::default()
    })]

    /// Any bytes: an error or a message, never a panic, and an accepted
    /// header never promises more than the maximum.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200),
                                   kind in 0usize..6, version in 1u16..3) {
        let opts = DecodeOptions { max_body: 1 << 16 };
        if let Ok(h) = Header::parse(&bytes, &opts) {
            prop_assert!(h.body_size <= opts.max_body);
            let _ = decode(&h, &bytes[HEADER_SIZE.min(bytes.len())..]);
        }
        // A valid header over an arbitrary body of each type.
        let body = &bytes[..];
        let mut wire = vec![0u8; HEADER_SIZE];
        let names = ["TRANSFORM", "IMAGE", "STATUS", "STRING", "NDARRAY", "POINT"];
        wire[0..2].copy_from_slice(&version.to_be_bytes());
        wire[2..2 + names[kind].len()].copy_from_slice(names[kind].as_bytes());
        wire[42..50].copy_from_slice(&(body.len() as u64).to_be_bytes());
        wire[50..58].copy_from_slice(&crc64(body).to_be_bytes());
        let h = Header::parse(&wire, &opts).unwrap();
        if let Ok(m) = decode(&h, body) {
            let _ = m.metadata().count();
        }
    }
}
