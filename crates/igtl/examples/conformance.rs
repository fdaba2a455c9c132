//! The Rust side of `tools/igtl/conformance.sh`: `decode FILE...` prints
//! each message's content on one line in the reference peer's format;
//! `encode DIR` writes the messages the reference peer writes, encoded
//! here.

use sonoservo_igtl::{
    Content, DecodeOptions, Header, Image, NdArray, ScalarType, Status, Text, Transform, decode,
    encode,
};

/// `%g` for the values used here: six decimals, trailing zeros dropped.
fn g(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

fn line(wire: &[u8]) -> Result<String, String> {
    let h = Header::parse(wire, &DecodeOptions::default()).map_err(|e| e.to_string())?;
    let m = decode(&h, wire.get(58..).unwrap_or(&[])).map_err(|e| e.to_string())?;
    let mut out = format!("{} {}", h.type_str(), h.device_str());
    match m.content {
        Content::Transform(t) => {
            let m = t.to_matrix();
            for r in 0..3 {
                for c in 0..4 {
                    out += &format!(" {}", g(m[(r, c)]));
                }
            }
        }
        Content::Image(i) => {
            let col = |k: usize| {
                let v = &i.matrix[3 * k..3 * k + 3];
                g(v.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt())
            };
            out += &format!(" {} {} {}", i.size[0], i.size[1], i.size[2]);
            out += &format!(" {} {} {}", col(0), col(1), col(2));
            for v in &i.matrix[9..] {
                out += &format!(" {}", g(f64::from(*v)));
            }
            for p in i.data {
                out += &format!(" {p}");
            }
        }
        Content::Status(s) => out += &format!(" {} {} {}|{}", s.code, s.subcode, s.name, s.message),
        Content::Text(t) => out += &format!(" {}", String::from_utf8_lossy(t.bytes)),
        Content::NdArray(a) => {
            for k in 0..a.len() {
                out += &format!(" {}", g(a.f64_at(k).ok_or("not float64")?));
            }
        }
        Content::Other(_) => return Err("unknown type".into()),
    }
    Ok(out)
}

fn write_all(dir: &str) -> Result<(), String> {
    let stamp = (1000u64 << 32) | 0x8000_0000;
    let pixels: Vec<u8> = (0..12).collect();
    let sizes = 6u16.to_be_bytes();
    let values: Vec<u8> = [0.01f64, -0.02, 0.0, 0.1, 0.0, -0.25]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    let messages = [
        (
            "rust_transform.bin",
            "ProbeToBase",
            Content::Transform(Transform {
                matrix: [
                    0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 10.5, -20.25, 30.0,
                ],
            }),
        ),
        (
            "rust_image.bin",
            "Image",
            Content::Image(Image {
                components: 1,
                scalar: ScalarType::Uint8,
                big_endian: true,
                ras: true,
                size: [4, 3, 1],
                matrix: [0.1, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 3.0],
                offset: [0, 0, 0],
                subvolume: [4, 3, 1],
                data: &pixels,
            }),
        ),
        (
            "rust_status.bin",
            "Status",
            Content::Status(Status {
                code: 1,
                subcode: -5,
                name: "OK",
                message: "probe stopped",
            }),
        ),
        (
            "rust_string.bin",
            "Text",
            Content::Text(Text {
                encoding: 3,
                bytes: b"probe on tissue",
            }),
        ),
        (
            "rust_ndarray.bin",
            "ProbeTwist",
            Content::NdArray(NdArray {
                scalar: ScalarType::Float64,
                sizes: &sizes,
                data: &values,
            }),
        ),
    ];
    let mut wire = Vec::new();
    for (file, device, content) in messages {
        encode(&mut wire, 1, device, stamp, &content).map_err(|e| e.to_string())?;
        std::fs::write(format!("{dir}/{file}"), &wire).map_err(|e| format!("{file}: {e}"))?;
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("encode") if args.len() == 2 => write_all(&args[1]),
        Some("decode") => args[1..].iter().try_for_each(|f| {
            let wire = std::fs::read(f).map_err(|e| format!("{f}: {e}"))?;
            println!("{}", line(&wire).map_err(|e| format!("{f}: {e}"))?);
            Ok(())
        }),
        _ => Err("usage: conformance encode DIR | decode FILE...".into()),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
