//! A peer for live conformance with pyigtl (`tools/igtl/live.py`): what a
//! pyigtl server streams, decoded by the node's link; and the messages the
//! node's kind sends, for a pyigtl client to check.
//!
//!     igtl_peer recv HOST:PORT N      # print the first N IMAGE/TRANSFORM/STRING
//!     igtl_peer send PORT VERSION     # serve one client: IMAGE, TRANSFORM, STRING
#![allow(clippy::print_stdout)]

use std::net::{TcpListener, TcpStream};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use sonoservo_geometry::PixelMapping;
use sonoservo_geometry::pose::pose_from_rpy;
use sonoservo_igtl::{Content, DecodeOptions, Image, ScalarType, Text};
use sonoservo_node::{Link, Poll, image_matrix, mapping_from_image, transform_from_pose};

/// The frame sent: 64 × 48, pixel (i, j) = (7i + 13j) mod 256.
const COLS: usize = 64;
const ROWS: usize = 48;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["recv", addr, n] => n
            .parse()
            .map_err(|e| format!("{n}: {e}"))
            .and_then(|n| recv(addr, n)),
        ["send", port, version] => match (port.parse(), version.parse()) {
            (Ok(p), Ok(v)) => send(p, v),
            _ => Err("send PORT VERSION".into()),
        },
        _ => Err("usage: igtl_peer recv HOST:PORT N | igtl_peer send PORT VERSION".into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("igtl_peer: {e}");
            ExitCode::FAILURE
        }
    }
}

fn recv(addr: &str, n: usize) -> Result<(), String> {
    let stream = TcpStream::connect(addr).map_err(|e| e.to_string())?;
    let mut link = Link::new(stream, DecodeOptions::default()).map_err(|e| e.to_string())?;
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut printed = 0;
    while printed < n {
        if link.poll(deadline).map_err(|e| e.to_string())? == Poll::Timeout {
            return Err(format!("{printed} of {n} messages in 20 s"));
        }
        let m = match link.message() {
            Some(Ok(m)) => m,
            Some(Err(e)) => return Err(e.to_string()),
            None => continue,
        };
        let (v, dev) = (m.header.version, m.header.device_str());
        let meta: Vec<String> = m
            .metadata()
            .map(|(k, _, val)| format!("{k}={}", String::from_utf8_lossy(val)))
            .collect();
        match m.content {
            Content::Image(img) => {
                let map = mapping_from_image(&img, 1e-3).map_err(|e| e.to_string())?;
                let sum: u64 = img.data.iter().map(|&b| u64::from(b)).sum();
                println!(
                    "IMAGE {dev} v{v} size {}x{}x{} sx {:.6e} sy {:.6e} ixc {:.4} iyc {:.4} sum {sum} meta {}",
                    img.size[0],
                    img.size[1],
                    img.size[2],
                    map.sx(),
                    map.sy(),
                    map.centre().x,
                    map.centre().y,
                    meta.join(",")
                );
            }
            Content::Transform(t) => {
                let vals: Vec<String> = t.matrix.iter().map(|x| format!("{x:.4}")).collect();
                println!("TRANSFORM {dev} v{v} {}", vals.join(" "));
            }
            Content::Text(t) => {
                println!("STRING {dev} v{v} {}", String::from_utf8_lossy(t.bytes));
            }
            _ => continue,
        }
        printed += 1;
    }
    Ok(())
}

fn send(port: u16, version: u16) -> Result<(), String> {
    let listener = TcpListener::bind(("127.0.0.1", port)).map_err(|e| e.to_string())?;
    println!("listening");
    let (stream, _) = listener.accept().map_err(|e| e.to_string())?;
    let mut link = Link::new(stream, DecodeOptions::default()).map_err(|e| e.to_string())?;
    let data: Vec<u8> = (0..ROWS * COLS)
        .map(|p| ((7 * (p % COLS) + 13 * (p / COLS)) % 256) as u8)
        .collect();
    // 0.2 mm columns, 0.3 mm rows growing with depth, column 0 at x = −6.3
    // mm, row 0 at the probe's face.
    let mapping = PixelMapping::new(2e-4, -3e-4, 31.5, 0.0).map_err(|e| e.to_string())?;
    let image = Image {
        components: 1,
        scalar: ScalarType::Uint8,
        big_endian: true,
        ras: true,
        size: [COLS as u16, ROWS as u16, 1],
        matrix: image_matrix(&mapping, COLS, ROWS, 1e-3),
        offset: [0; 3],
        subvolume: [COLS as u16, ROWS as u16, 1],
        data: &data,
    };
    let ts = sonoservo_node::timestamp(1000.5);
    let e = |e: sonoservo_node::LinkError| e.to_string();
    link.send(version, "Image", ts, &Content::Image(image))
        .map_err(e)?;
    let pose = pose_from_rpy(
        &Vector3::new(0.0105, -0.02025, 0.03),
        &Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
    );
    link.send(
        version,
        "ProbeToBase",
        ts,
        &Content::Transform(transform_from_pose(&pose, 1e-3)),
    )
    .map_err(e)?;
    let text = Text {
        encoding: 3,
        bytes: b"12.5 30.25",
    };
    link.send(version, "Seed", ts, &Content::Text(text))
        .map_err(e)?;
    // Until the client has read them and left.
    let deadline = Instant::now() + Duration::from_secs(20);
    while let Ok(Poll::Ready) = link.poll(deadline) {}
    Ok(())
}
