//! The node on a misbehaving peer: a stall, half a message, garbage, a
//! 4 GB size claim, out-of-order and jumping poses, a killed peer. Each
//! gives a zero twist with a STATUS within one period (of the fault's
//! detection), a log line, and no panic; the run ends cleanly.

use std::net::TcpListener;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Translation3};
use sonoservo_igtl::{Content, DecodeOptions};
use sonoservo_node::scanner::{ScannerOptions, send_frame};
use sonoservo_node::{Event, Fault, Link, Node, NodeOptions, timestamp};
use sonoservo_sim::bmode::Frame;
use sonoservo_tests::igtl::{endless_task2_bmode, seed_px, task2_frames};

const DT: f64 = 0.04;

/// A node in a thread on a listener the test's peer holds; its events,
/// stamped, on a channel. The node gives up 0.3 s after losing the peer.
struct Rig {
    listener: TcpListener,
    events: mpsc::Receiver<(Instant, Event)>,
    node: std::thread::JoinHandle<sonoservo_sim::Run>,
    frames: Vec<(Frame, Isometry3<f64>)>,
}

fn rig() -> Rig {
    let sc = endless_task2_bmode().unwrap();
    let frames = task2_frames(&sc, 3).unwrap();
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let node = Node::new(
        &sc,
        NodeOptions {
            seed_px: Some(seed_px(&sc).unwrap()),
            give_up_after: Duration::from_millis(300),
            reconnect_first: Duration::from_millis(20),
            ..NodeOptions::default()
        },
    )
    .unwrap();
    let (tx, events) = mpsc::channel();
    let node = std::thread::spawn(move || {
        node.run(
            &addr,
            |_| true,
            |e| {
                let _ = tx.send((Instant::now(), e.clone()));
            },
        )
        .unwrap()
    });
    Rig {
        listener,
        events,
        node,
        frames,
    }
}

fn accept(r: &Rig) -> Link {
    let (s, _) = r.listener.accept().unwrap();
    Link::new(s, DecodeOptions::default()).unwrap()
}

/// Sends `n` good frames from frame index `from`, each answered.
fn good_frames(r: &Rig, link: &mut Link, from: usize, n: usize) {
    for k in from..from + n {
        let (f, p) = &r.frames[k % r.frames.len()];
        send_frame(
            link,
            &ScannerOptions::default(),
            timestamp(k as f64 * DT),
            f,
            p,
            None,
        )
        .unwrap();
        wait_for(link, Duration::from_secs(10), |c, _| {
            matches!(c, Content::NdArray(_))
        })
        .expect("a twist for each frame");
    }
}

/// Reads until a message satisfies `want`; the time it came, or None.
fn wait_for(
    link: &mut Link,
    within: Duration,
    mut want: impl FnMut(&Content<'_>, &str) -> bool,
) -> Option<Instant> {
    let deadline = Instant::now() + within;
    while let Ok(p) = link.poll(deadline) {
        if p == sonoservo_node::Poll::Timeout {
            return None;
        }
        if let Some(Ok(m)) = link.message()
            && want(&m.content, m.header.device_str())
        {
            return Some(Instant::now());
        }
    }
    None
}

fn zero_twist(c: &Content<'_>) -> bool {
    matches!(c, Content::NdArray(a) if (0..6).all(|i| a.f64_at(i) == Some(0.0)))
}

/// The STATUS with `code`, then a zero twist; the time of the STATUS.
fn status_then_zero(link: &mut Link, code: u16, within: Duration) -> Instant {
    let at = wait_for(
        link,
        within,
        |c, _| matches!(c, Content::Status(s) if s.code == code),
    )
    .unwrap_or_else(|| panic!("no STATUS {code}"));
    wait_for(link, Duration::from_secs(1), |c, _| zero_twist(c)).expect("a zero twist");
    at
}

fn has_fault(r: &Rig, pred: impl Fn(&Fault) -> bool) -> Instant {
    r.events
        .try_iter()
        .find_map(|(t, e)| matches!(&e, Event::Fault(f) if pred(f)).then_some(t))
        .expect("the fault's log line")
}

/// The node ends (gives up on the lost peer) without a panic.
fn ends(r: Rig, link: Link) {
    drop(link);
    drop(r.listener);
    let run = r.node.join().expect("no panic");
    assert!(matches!(run.outcome, sonoservo_sim::Outcome::Failed(_)));
}

/// A period, and room for a test machine's scheduling.
fn period() -> Duration {
    Duration::from_secs_f64(DT) + Duration::from_millis(100)
}

#[test]
fn a_stalled_peer_gets_a_zero_twist_after_three_periods() {
    let r = rig();
    let mut link = accept(&r);
    good_frames(&r, &mut link, 0, 3);
    let last = Instant::now();
    let at = status_then_zero(&mut link, 7, Duration::from_secs(2));
    let stale = Duration::from_secs_f64(3.0 * DT);
    assert!(at - last >= stale, "{:?}", at - last);
    assert!(at - last <= stale + period(), "{:?}", at - last);
    has_fault(&r, |f| matches!(f, Fault::Stale { what: "image", .. }));
    // Healthy again: the servo resumes after three frames.
    good_frames(&r, &mut link, 3, 4);
    assert!(
        r.events
            .try_iter()
            .any(|(_, e)| matches!(e, Event::Resumed { .. }))
    );
    ends(r, link);
}

#[test]
fn half_a_message_then_silence_is_a_stall() {
    let r = rig();
    let mut link = accept(&r);
    good_frames(&r, &mut link, 0, 2);
    let mut wire = Vec::new();
    let (f, _) = &r.frames[0];
    let img = sonoservo_igtl::Image {
        components: 1,
        scalar: sonoservo_igtl::ScalarType::Uint8,
        big_endian: true,
        ras: true,
        size: [f.cols as u16, f.rows as u16, 1],
        matrix: sonoservo_node::image_matrix(&f.mapping, f.cols, f.rows, 1e-3),
        offset: [0; 3],
        subvolume: [f.cols as u16, f.rows as u16, 1],
        data: &f.data,
    };
    sonoservo_igtl::encode(
        &mut wire,
        1,
        "Image",
        timestamp(2.0 * DT),
        &Content::Image(img),
    )
    .unwrap();
    link.send_raw(&wire[..wire.len() / 2]).unwrap();
    status_then_zero(&mut link, 7, Duration::from_secs(2));
    ends(r, link);
}

#[test]
fn garbage_and_a_4_gb_claim_are_refused_and_the_node_reconnects() {
    let r = rig();
    let mut link = accept(&r);
    good_frames(&r, &mut link, 0, 2);
    let sent = Instant::now();
    link.send_raw(&[0x47; 58]).unwrap();
    let at = status_then_zero(&mut link, 17, Duration::from_secs(2));
    assert!(at - sent <= period(), "{:?}", at - sent);
    has_fault(
        &r,
        |f| matches!(f, Fault::Unframeable(m) if m.contains("version")),
    );
    // A new connection: it first hears the zero twist.
    let mut link = accept(&r);
    wait_for(&mut link, Duration::from_secs(1), |c, _| zero_twist(c)).expect("zero first");
    good_frames(&r, &mut link, 2, 2);
    // A header claiming a 4 GB body: refused before any of it is read.
    let mut header = [0u8; 58];
    header[1] = 1;
    header[2..7].copy_from_slice(b"IMAGE");
    header[14..19].copy_from_slice(b"Image");
    header[42..50].copy_from_slice(&(4u64 << 30).to_be_bytes());
    let sent = Instant::now();
    link.send_raw(&header).unwrap();
    let at = status_then_zero(&mut link, 17, Duration::from_secs(2));
    assert!(at - sent <= period(), "{:?}", at - sent);
    has_fault(
        &r,
        |f| matches!(f, Fault::Unframeable(m) if m.contains("at most")),
    );
    let link = accept(&r);
    ends(r, link);
}

#[test]
fn a_corrupt_body_old_frames_and_a_pose_jump_zero_the_twist() {
    let r = rig();
    let mut link = accept(&r);
    good_frames(&r, &mut link, 0, 3);
    // A pose message whose CRC does not match its body.
    let mut wire = Vec::new();
    let t = sonoservo_node::transform_from_pose(&r.frames[0].1, 1e-3);
    sonoservo_igtl::encode(
        &mut wire,
        1,
        "ProbeToBase",
        timestamp(3.0 * DT),
        &Content::Transform(t),
    )
    .unwrap();
    wire[60] ^= 1;
    link.send_raw(&wire).unwrap();
    status_then_zero(&mut link, 9, period());
    // An image older than the last one.
    let (f, p) = &r.frames[0];
    send_frame(
        &mut link,
        &ScannerOptions::default(),
        timestamp(0.5 * DT),
        f,
        p,
        None,
    )
    .unwrap();
    status_then_zero(&mut link, 2, period());
    has_fault(&r, |f| matches!(f, Fault::OutOfOrder { .. }));
    // A pose 2 cm from the last.
    let jumped = Translation3::new(0.02, 0.0, 0.0) * p;
    send_frame(
        &mut link,
        &ScannerOptions::default(),
        timestamp(4.0 * DT),
        f,
        &jumped,
        None,
    )
    .unwrap();
    status_then_zero(&mut link, 3, period());
    has_fault(&r, |f| matches!(f, Fault::PoseJump { .. }));
    ends(r, link);
}

#[test]
fn a_killed_peer_is_noticed_within_a_period_and_retried() {
    let r = rig();
    let mut link = accept(&r);
    good_frames(&r, &mut link, 0, 3);
    let killed = Instant::now();
    drop(link);
    let deadline = killed + Duration::from_secs(2);
    let at = loop {
        if let Ok((t, Event::Fault(Fault::Disconnected(_)))) = r
            .events
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            break t;
        }
        assert!(Instant::now() < deadline, "no disconnection logged");
    };
    assert!(at - killed <= period(), "{:?}", at - killed);
    // It reconnects, and the new peer first hears a zero twist.
    let mut link = accept(&r);
    wait_for(&mut link, Duration::from_secs(1), |c, _| zero_twist(c)).expect("zero first");
    ends(r, link);
}
