//! Whatever a peer sends, the node does not panic: valid messages (a pose,
//! a small frame, a click) with bytes flipped, cut, inserted or replaced
//! by noise, streamed to a node until the peer leaves (`cargo xtask fuzz`
//! runs more cases).

use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use sonoservo_igtl::{Content, DecodeOptions, Image, ScalarType, Text, encode};
use sonoservo_node::{Link, Node, NodeOptions, timestamp, transform_from_pose};
use sonoservo_tests::igtl::endless_task2_bmode;

/// A pose, a 24 × 16 frame and a click, as a scanner would send them.
fn valid_stream() -> Vec<u8> {
    let mut all = Vec::new();
    let mut one = Vec::new();
    let ts = timestamp(1.0);
    let pose = transform_from_pose(&nalgebra::Isometry3::identity(), 1e-3);
    encode(&mut one, 1, "ProbeToBase", ts, &Content::Transform(pose)).unwrap();
    all.extend_from_slice(&one);
    let data: Vec<u8> = (0..24 * 16).map(|i| (i * 37 % 256) as u8).collect();
    let image = Image {
        components: 1,
        scalar: ScalarType::Uint8,
        big_endian: true,
        ras: true,
        size: [24, 16, 1],
        matrix: [
            0.2, 0.0, 0.0, 0.0, -0.2, 0.0, 0.0, 0.0, 1.0, 0.0, -20.0, 0.0,
        ],
        offset: [0; 3],
        subvolume: [24, 16, 1],
        data: &data,
    };
    encode(&mut one, 2, "Image", ts, &Content::Image(image)).unwrap();
    all.extend_from_slice(&one);
    let seed = Text {
        encoding: 3,
        bytes: b"12 8",
    };
    encode(&mut one, 1, "Seed", ts, &Content::Text(seed)).unwrap();
    all.extend_from_slice(&one);
    all
}

#[derive(Debug, Clone)]
enum Edit {
    Flip(usize, u8),
    Cut(usize),
    Insert(usize, Vec<u8>),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1u8..=255).prop_map(|(i, b)| Edit::Flip(i, b)),
        any::<usize>().prop_map(Edit::Cut),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 1..80)
        )
            .prop_map(|(i, v)| Edit::Insert(i, v)),
    ]
}

/// Streams `bytes` to a fresh node and closes; the node must read them
/// all without a panic.
fn feed(bytes: &[u8]) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let sc = endless_task2_bmode().unwrap();
    let mut node = Node::new(&sc, NodeOptions::default()).unwrap();
    let payload = bytes.to_vec();
    let peer = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        let _ = s.write_all(&payload);
    });
    let mut link = Link::new(TcpStream::connect(addr).unwrap(), DecodeOptions::default()).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        if node.poll(&mut link, |_| true, |_| {}).is_err() {
            break;
        }
    }
    peer.join().unwrap();
}

proptest! {
    #![proptest_config(sonoservo_tests::config(48))]

    #[test]
    fn edited_messages_never_panic_the_node(edits in proptest::collection::vec(edit(), 1..6)) {
        let mut bytes = valid_stream();
        for e in edits {
            let n = bytes.len().max(1);
            match e {
                Edit::Flip(i, b) => { let i = i % n; if i < bytes.len() { bytes[i] ^= b; } }
                Edit::Cut(i) => bytes.truncate(i % n),
                Edit::Insert(i, v) => { let i = i % n; bytes.splice(i..i, v); }
            }
        }
        feed(&bytes);
    }

    #[test]
    fn noise_never_panics_the_node(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        feed(&bytes);
    }
}
