//! OpenIGTLink recordings: a file of messages as they crossed a link, each
//! header and body back to back (what a capture of the stream, or pyigtl's
//! `pack()` of each message written in turn, gives), read into the frames
//! and the probe poses they carry. Each IMAGE is paired with the TRANSFORM
//! of the probe pose whose timestamp is nearest, as the servo node pairs
//! them live.

use nalgebra::Isometry3;
use sonoservo_geometry::PixelMapping;
use sonoservo_igtl::{
    Content, DecodeOptions, HEADER_SIZE, Header, Image, ScalarType, decode, encode,
};

use crate::NodeError;
use crate::link::{seconds, timestamp};
use crate::wire::{frame_of, image_matrix, pose_from_transform, transform_from_pose};

/// What [`read_recording`] looks for.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingOptions {
    /// The IMAGE device of the frames. Default `Image`.
    pub image_device: String,
    /// The TRANSFORM device of the probe pose `bMs`. Default `ProbeToBase`.
    pub pose_device: String,
    /// The length unit of the messages, m (10⁻³: PLUS and 3D Slicer).
    pub unit: f64,
    /// The largest gap between an image's timestamp and its pose's, s.
    /// Default 0.02 (half a period at 25 Hz).
    pub max_skew: f64,
}

impl Default for RecordingOptions {
    fn default() -> Self {
        Self {
            image_device: "Image".into(),
            pose_device: "ProbeToBase".into(),
            unit: 1e-3,
            max_skew: 0.02,
        }
    }
}

/// One frame of a recording and the probe pose it was taken at.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedFrame {
    /// The image's timestamp, s.
    pub time: f64,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The 8-bit pixels, row-major.
    pub data: Vec<u8>,
    /// The pixel mapping (eq. 1) from the IMAGE's matrix.
    pub mapping: PixelMapping,
    /// The probe pose `bMs` of the nearest TRANSFORM.
    pub b_m_s: Isometry3<f64>,
}

/// A recording's frames, in the order of the file, and the images left
/// without a pose within [`RecordingOptions::max_skew`].
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The frames with their poses.
    pub frames: Vec<RecordedFrame>,
    /// Images of the device with no pose near enough in time.
    pub unpaired_images: usize,
}

/// Reads a recording's `bytes`, keeping every paired frame's pixels (a
/// sweep's worth: 10 frames of 576 × 768 are 4.4 MB). Errors: a message cut short, a CRC that
/// does not match, an image that is not a whole 2-D uint8 frame in the
/// probe frame, a pose that is not a rigid motion, or no frame at all.
/// Messages of other types and devices are passed over.
pub fn read_recording(bytes: &[u8], opts: &RecordingOptions) -> Result<Recording, NodeError> {
    if !(opts.unit > 0.0 && opts.unit.is_finite() && opts.max_skew >= 0.0) {
        return Err(NodeError::Setup(
            "recording: the unit must be positive and the skew not negative".into(),
        ));
    }
    let mut images = Vec::new();
    let mut poses = Vec::new();
    let mut at = 0;
    let mut index = 0;
    while at < bytes.len() {
        let bad = |why: String| {
            NodeError::BadMessage(format!("recording: message {index} at byte {at}: {why}"))
        };
        let header = Header::parse(&bytes[at..], &DecodeOptions::default())
            .map_err(|e| bad(e.to_string()))?;
        let start = at + HEADER_SIZE;
        let end = usize::try_from(header.body_size)
            .ok()
            .and_then(|n| start.checked_add(n))
            .filter(|&end| end <= bytes.len())
            .ok_or_else(|| bad("the file ends inside its body".into()))?;
        let message = decode(&header, &bytes[start..end]).map_err(|e| bad(e.to_string()))?;
        let time = seconds(header.timestamp);
        match message.content {
            Content::Image(img) if header.device_str() == opts.image_device => {
                let (image, mapping) = frame_of(&img, opts.unit).map_err(|e| bad(e.to_string()))?;
                images.push((time, image.width, image.height, image.data, mapping));
            }
            Content::Transform(t) if header.device_str() == opts.pose_device => {
                poses.push((
                    time,
                    pose_from_transform(&t, opts.unit).map_err(|e| bad(e.to_string()))?,
                ));
            }
            _ => {}
        }
        at = end;
        index += 1;
    }
    // In time order (stable: a file's order among equal times), so that
    // each image's nearest pose is one of the two around it.
    poses.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut frames = Vec::with_capacity(images.len());
    let mut unpaired_images = 0;
    for (time, width, height, data, mapping) in images {
        let after = poses.partition_point(|p| p.0 < time);
        let nearest = [after.checked_sub(1), Some(after)]
            .into_iter()
            .flatten()
            .filter_map(|i| poses.get(i))
            .min_by(|a, b| (a.0 - time).abs().total_cmp(&(b.0 - time).abs()))
            .filter(|p| (p.0 - time).abs() <= opts.max_skew);
        match nearest {
            Some(&(_, b_m_s)) => frames.push(RecordedFrame {
                time,
                width,
                height,
                data: data.to_vec(),
                mapping,
                b_m_s,
            }),
            None => unpaired_images += 1,
        }
    }
    if frames.is_empty() {
        return Err(NodeError::BadMessage(format!(
            "recording: no IMAGE \"{}\" with a TRANSFORM \"{}\" within {} s",
            opts.image_device, opts.pose_device, opts.max_skew
        )));
    }
    Ok(Recording {
        frames,
        unpaired_images,
    })
}

/// Appends one frame to a recording in `out`: the TRANSFORM of its probe
/// pose `bMs`, then its IMAGE (one uint8 component, its matrix in the
/// probe frame), both at `time` (s), as [`read_recording`] reads them and
/// a scanner sends them (header version 1).
pub fn append_frame(
    out: &mut Vec<u8>,
    opts: &RecordingOptions,
    time: f64,
    (width, height, data): (usize, usize, &[u8]),
    mapping: &PixelMapping,
    b_m_s: &Isometry3<f64>,
) -> Result<(), NodeError> {
    let bad = |e: sonoservo_igtl::IgtlError| NodeError::Setup(format!("recording: {e}"));
    let size = |n: usize| {
        u16::try_from(n).map_err(|_| {
            NodeError::Setup("recording: a frame over 65535 pixels wide or high".into())
        })
    };
    let (w, h) = (size(width)?, size(height)?);
    if data.len() != width * height {
        return Err(NodeError::Setup(
            "recording: the pixels do not fill the frame".into(),
        ));
    }
    let image = Image {
        components: 1,
        scalar: ScalarType::Uint8,
        big_endian: true,
        ras: true,
        size: [w, h, 1],
        matrix: image_matrix(mapping, width, height, opts.unit),
        offset: [0; 3],
        subvolume: [w, h, 1],
        data,
    };
    let ts = timestamp(time);
    let mut message = Vec::new();
    let pose = Content::Transform(transform_from_pose(b_m_s, opts.unit));
    encode(&mut message, 1, &opts.pose_device, ts, &pose).map_err(bad)?;
    out.extend_from_slice(&message);
    encode(
        &mut message,
        1,
        &opts.image_device,
        ts,
        &Content::Image(image),
    )
    .map_err(bad)?;
    out.extend_from_slice(&message);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three frames with their poses (the pose 1 ms after the image), a
    /// message of another device between them, and one image whose pose
    /// is too late: read back, paired, and a cut or corrupted file refused
    /// with the message it failed on.
    #[test]
    fn a_recording_reads_back_paired_and_bad_files_are_refused() {
        let mapping = PixelMapping::new(1e-4, 1e-4, 15.5, -3.0).unwrap();
        let data: Vec<u8> = (0..32 * 24).map(|i| (i % 251) as u8).collect();
        let opts = RecordingOptions::default();
        let mut file = Vec::new();
        let mut buf = Vec::new();
        let pose = |k: f64| Isometry3::translation(0.001 * k, -0.04, 0.002);
        for k in 0..3 {
            let t = f64::from(k) * 0.04;
            let other = Content::Transform(transform_from_pose(&pose(9.0), 1e-3));
            encode(&mut buf, 1, "Other", timestamp(t), &other).unwrap();
            file.extend_from_slice(&buf);
            append_frame(
                &mut file,
                &opts,
                t,
                (32, 24, &data),
                &mapping,
                &pose(f64::from(k)),
            )
            .unwrap();
        }
        let mut late = Vec::new();
        append_frame(&mut late, &opts, 1.0, (32, 24, &data), &mapping, &pose(0.0)).unwrap();
        // Its IMAGE alone (the TRANSFORM first, then the IMAGE).
        let transform_len = HEADER_SIZE + 48;
        file.extend_from_slice(&late[transform_len..]);
        let r = read_recording(&file, &RecordingOptions::default()).unwrap();
        assert_eq!(r.frames.len(), 3);
        assert_eq!(r.unpaired_images, 1);
        for (k, f) in r.frames.iter().enumerate() {
            let want = pose(k as f64).translation.vector;
            assert!((f.b_m_s.translation.vector - want).norm() < 1e-9);
            assert_eq!((f.width, f.height), (32, 24));
            assert_eq!(f.data, data);
            assert!((f.mapping.centre() - mapping.centre()).norm() < 1e-3);
        }
        let cut = read_recording(&file[..file.len() - 10], &RecordingOptions::default());
        assert!(matches!(cut, Err(NodeError::BadMessage(m)) if m.contains("message 9 ")));
        let mut corrupt = file.clone();
        corrupt[HEADER_SIZE + 5] ^= 1;
        let crc = read_recording(&corrupt, &RecordingOptions::default());
        assert!(matches!(crc, Err(NodeError::BadMessage(m)) if m.contains("message 0")));
        let none = RecordingOptions {
            pose_device: "Tracker".into(),
            ..RecordingOptions::default()
        };
        assert!(read_recording(&file, &none).is_err());
        assert!(read_recording(&[], &RecordingOptions::default()).is_err());
    }
}
