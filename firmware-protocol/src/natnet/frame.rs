//! Frames of data (`NAT_FRAMEOFDATA`): the frame number, the rigid bodies, the timestamps and the
//! frame's flags; every other section (marker sets, skeletons, assets, labelled markers, force
//! plates, devices) is checked and skipped by the sizes the format gives.

use super::reader::Reader;
use super::writer::Writer;
use super::{message, NatNetError, Packet, Version};

/// A rigid body's `params` bit: tracked in this frame.
pub const RIGID_BODY_TRACKED: i16 = 0x01;
/// A frame's `params` bit: Motive is recording.
pub const FRAME_RECORDING: i16 = 0x01;
/// A frame's `params` bit: the list of tracked models changed (ask for the model definitions
/// again).
pub const FRAME_MODELS_CHANGED: i16 = 0x02;

/// Bytes of one rigid body in a frame (3.0+).
const RIGID_BODY_BYTES: usize = 38;
/// Bytes of one labelled marker (3.0+).
const LABELED_MARKER_BYTES: usize = 26;
/// Bytes of one marker position.
const POINT_BYTES: usize = 12;

/// One rigid body of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// Streaming id.
    pub id: i32,
    /// Position, m, in Motive's frame.
    pub position: [f32; 3],
    /// Orientation, unit quaternion in the wire's order (qx, qy, qz, qw).
    pub orientation: [f32; 4],
    /// Mean marker error, m.
    pub mean_error: f32,
    /// Flags ([`RIGID_BODY_TRACKED`]).
    pub params: i16,
}

impl RigidBody {
    /// Whether Motive tracked it in this frame.
    #[must_use]
    pub const fn tracking_valid(&self) -> bool {
        self.params & RIGID_BODY_TRACKED != 0
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, NatNetError> {
        Ok(Self {
            id: r.i32("rigid body id")?,
            position: r.f32s("rigid body position")?,
            orientation: r.f32s("rigid body orientation")?,
            mean_error: r.f32("rigid body mean error")?,
            params: r.i16("rigid body params")?,
        })
    }

    fn write(&self, w: &mut Writer<'_>) -> Result<(), NatNetError> {
        w.i32(self.id)?;
        w.f32s(&self.position)?;
        w.f32s(&self.orientation)?;
        w.f32(self.mean_error)?;
        w.i16(self.params)
    }
}

/// A frame of data, checked from end to end, with its rigid bodies borrowed from the message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameOfData<'a> {
    /// Motive's frame number.
    pub frame_number: i32,
    rigid_bodies: &'a [u8],
    /// SMPTE timecode (hh:mm:ss:ff packed in bytes).
    pub timecode: u32,
    /// Timecode subframe.
    pub timecode_subframe: u32,
    /// Seconds since Motive started.
    pub timestamp_s: f64,
    /// When the cameras exposed this frame (middle of the exposure), in ticks of the server's
    /// clock ([`ServerInfo::clock_frequency_hz`](super::ServerInfo::clock_frequency_hz)).
    pub mid_exposure_ticks: u64,
    /// When Motive received the cameras' data, ticks.
    pub data_received_ticks: u64,
    /// When Motive sent this frame, ticks.
    pub transmit_ticks: u64,
    /// A precision (PTP) timestamp, seconds and fraction (4.1+; zero when none).
    pub precision_timestamp: Option<(u32, u32)>,
    /// Flags ([`FRAME_RECORDING`], [`FRAME_MODELS_CHANGED`]).
    pub params: i16,
}

/// Reads a section's byte size (4.1+) before its entries.
fn section_size(
    r: &mut Reader<'_>,
    v: Version,
    what: &'static str,
) -> Result<Option<(i32, usize)>, NatNetError> {
    if v.at_least(4, 1) {
        Ok(Some((r.i32(what)?, r.position())))
    } else {
        Ok(None)
    }
}

/// Checks a section's declared byte size against the bytes its entries took.
fn check_size(
    r: &Reader<'_>,
    size: Option<(i32, usize)>,
    what: &'static str,
) -> Result<(), NatNetError> {
    if let Some((declared, start)) = size {
        let actual = r.position() - start;
        if usize::try_from(declared).ok() != Some(actual) {
            return Err(NatNetError::SizeMismatch {
                what,
                declared,
                actual,
            });
        }
    }
    Ok(())
}

/// Skips force plates or devices: id, channels, each with its frames of `f32`.
fn skip_channels(r: &mut Reader<'_>, what: &'static str) -> Result<(), NatNetError> {
    r.i32(what)?;
    let channels = r.count(4, what)?;
    for _ in 0..channels {
        let frames = r.count(4, what)?;
        r.skip(4 * frames, what)?;
    }
    Ok(())
}

impl<'a> FrameOfData<'a> {
    /// The frame in a `NAT_FRAMEOFDATA` message.
    ///
    /// # Errors
    /// Another message, or as [`parse`](Self::parse).
    pub fn from_packet(packet: &Packet<'a>, version: Version) -> Result<Self, NatNetError> {
        if packet.id != message::FRAME_OF_DATA {
            return Err(NatNetError::UnexpectedMessage {
                expected: message::FRAME_OF_DATA,
                found: packet.id,
            });
        }
        Self::parse(packet.payload, version)
    }

    /// The frame in `payload`, streamed at `version`: every section is checked (counts, 4.1's
    /// section sizes, strings, the end) before the frame is returned.
    ///
    /// # Errors
    /// A truncated or inconsistent frame, bytes after its end, an unsupported version.
    pub fn parse(payload: &'a [u8], version: Version) -> Result<Self, NatNetError> {
        let v = version.check_supported()?;
        let mut r = Reader::new(payload);
        let frame_number = r.i32("frame number")?;
        // Marker sets: name, markers.
        let n = r.count(5, "marker sets")?;
        let size = section_size(&mut r, v, "marker sets size")?;
        for _ in 0..n {
            r.cstr("marker set name")?;
            let markers = r.count(POINT_BYTES, "marker set markers")?;
            r.skip(POINT_BYTES * markers, "marker set markers")?;
        }
        check_size(&r, size, "marker sets")?;
        // The legacy unlabelled markers.
        let n = r.count(POINT_BYTES, "other markers")?;
        let size = section_size(&mut r, v, "other markers size")?;
        r.skip(POINT_BYTES * n, "other markers")?;
        check_size(&r, size, "other markers")?;
        // Rigid bodies: fixed-size entries, kept for the iterator.
        let n = r.count(RIGID_BODY_BYTES, "rigid bodies")?;
        let size = section_size(&mut r, v, "rigid bodies size")?;
        let rigid_bodies = r.bytes(RIGID_BODY_BYTES * n, "rigid bodies")?;
        check_size(&r, size, "rigid bodies")?;
        // Skeletons: id, bones (rigid bodies).
        let n = r.count(8, "skeletons")?;
        let size = section_size(&mut r, v, "skeletons size")?;
        for _ in 0..n {
            r.i32("skeleton id")?;
            let bones = r.count(RIGID_BODY_BYTES, "skeleton bones")?;
            r.skip(RIGID_BODY_BYTES * bones, "skeleton bones")?;
        }
        check_size(&r, size, "skeletons")?;
        if v.at_least(4, 1) {
            // Assets: id, rigid bodies, markers.
            let n = r.count(12, "assets")?;
            let size = section_size(&mut r, v, "assets size")?;
            for _ in 0..n {
                r.i32("asset id")?;
                let bodies = r.count(RIGID_BODY_BYTES, "asset rigid bodies")?;
                r.skip(RIGID_BODY_BYTES * bodies, "asset rigid bodies")?;
                let markers = r.count(LABELED_MARKER_BYTES, "asset markers")?;
                r.skip(LABELED_MARKER_BYTES * markers, "asset markers")?;
            }
            check_size(&r, size, "assets")?;
        }
        let n = r.count(LABELED_MARKER_BYTES, "labeled markers")?;
        let size = section_size(&mut r, v, "labeled markers size")?;
        r.skip(LABELED_MARKER_BYTES * n, "labeled markers")?;
        check_size(&r, size, "labeled markers")?;
        for what in ["force plates", "devices"] {
            let n = r.count(8, what)?;
            let size = section_size(&mut r, v, what)?;
            for _ in 0..n {
                skip_channels(&mut r, what)?;
            }
            check_size(&r, size, what)?;
        }
        let timecode = r.u32("timecode")?;
        let timecode_subframe = r.u32("timecode subframe")?;
        let timestamp_s = r.f64("timestamp")?;
        let mid_exposure_ticks = r.u64("mid-exposure timestamp")?;
        let data_received_ticks = r.u64("data-received timestamp")?;
        let transmit_ticks = r.u64("transmit timestamp")?;
        let precision_timestamp = if v.at_least(4, 1) {
            Some((r.u32("precision seconds")?, r.u32("precision fraction")?))
        } else {
            None
        };
        let params = r.i16("frame params")?;
        r.i32("end of data")?;
        r.finish()?;
        Ok(Self {
            frame_number,
            rigid_bodies,
            timecode,
            timecode_subframe,
            timestamp_s,
            mid_exposure_ticks,
            data_received_ticks,
            transmit_ticks,
            precision_timestamp,
            params,
        })
    }

    /// The rigid bodies, in the frame's order.
    #[must_use]
    pub fn rigid_bodies(&self) -> RigidBodies<'a> {
        RigidBodies(Reader::new(self.rigid_bodies))
    }

    /// How many rigid bodies the frame holds.
    #[must_use]
    pub fn rigid_body_count(&self) -> usize {
        self.rigid_bodies.len() / RIGID_BODY_BYTES
    }

    /// The rigid body with streaming id `id`, if the frame has it.
    #[must_use]
    pub fn rigid_body(&self, id: i32) -> Option<RigidBody> {
        self.rigid_bodies().find(|b| b.id == id)
    }

    /// Whether the list of tracked models changed since the last frame.
    #[must_use]
    pub const fn models_changed(&self) -> bool {
        self.params & FRAME_MODELS_CHANGED != 0
    }

    /// Motive's latency for this frame (mid-exposure to transmission), s, with the server's
    /// clock at `clock_frequency_hz`; `None` without a clock or with the stamps out of order.
    #[must_use]
    pub fn server_latency_s(&self, clock_frequency_hz: u64) -> Option<f64> {
        if clock_frequency_hz == 0 || self.transmit_ticks < self.mid_exposure_ticks {
            return None;
        }
        Some((self.transmit_ticks - self.mid_exposure_ticks) as f64 / clock_frequency_hz as f64)
    }
}

/// The rigid bodies of a [`FrameOfData`] (checked when the frame was parsed).
#[derive(Debug, Clone, Copy)]
pub struct RigidBodies<'a>(Reader<'a>);

impl Iterator for RigidBodies<'_> {
    type Item = RigidBody;

    fn next(&mut self) -> Option<RigidBody> {
        if self.0.remaining() < RIGID_BODY_BYTES {
            return None;
        }
        RigidBody::read(&mut self.0).ok()
    }
}

/// What an encoded frame holds: rigid bodies, timestamps, flags (every other section empty).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameContent<'b> {
    /// Frame number.
    pub frame_number: i32,
    /// The rigid bodies.
    pub rigid_bodies: &'b [RigidBody],
    /// Seconds since the server started.
    pub timestamp_s: f64,
    /// Mid-exposure, ticks.
    pub mid_exposure_ticks: u64,
    /// Data received, ticks.
    pub data_received_ticks: u64,
    /// Transmission, ticks.
    pub transmit_ticks: u64,
    /// Frame flags.
    pub params: i16,
}

/// Writes a `NAT_FRAMEOFDATA` message of `content` as `version` lays it out into `out`; returns
/// its length.
///
/// # Errors
/// `out` too small, an unsupported version.
pub fn encode_frame(
    content: &FrameContent<'_>,
    version: Version,
    out: &mut [u8],
) -> Result<usize, NatNetError> {
    let v = version.check_supported()?;
    let mut w = Writer::new(out);
    w.header(message::FRAME_OF_DATA)?;
    w.i32(content.frame_number)?;
    let v41 = v.at_least(4, 1);
    // An empty section: count 0 (and size 0).
    let empty = |w: &mut Writer<'_>| -> Result<(), NatNetError> {
        w.i32(0)?;
        if v41 {
            w.i32(0)?;
        }
        Ok(())
    };
    empty(&mut w)?; // marker sets
    empty(&mut w)?; // other markers
    w.i32(i32::try_from(content.rigid_bodies.len()).unwrap_or(i32::MAX))?;
    let size = if v41 { Some(w.reserve_i32()?) } else { None };
    for b in content.rigid_bodies {
        b.write(&mut w)?;
    }
    if let Some(at) = size {
        w.patch_size(at);
    }
    empty(&mut w)?; // skeletons
    if v41 {
        empty(&mut w)?; // assets
    }
    empty(&mut w)?; // labeled markers
    empty(&mut w)?; // force plates
    empty(&mut w)?; // devices
    w.u32(0)?;
    w.u32(0)?;
    w.f64(content.timestamp_s)?;
    w.u64(content.mid_exposure_ticks)?;
    w.u64(content.data_received_ticks)?;
    w.u64(content.transmit_ticks)?;
    if v41 {
        w.u32(0)?;
        w.u32(0)?;
    }
    w.i16(content.params)?;
    w.i32(0)?;
    w.finish_message()
}
