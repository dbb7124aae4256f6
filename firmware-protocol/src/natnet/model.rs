//! Model definitions (`NAT_MODELDEF`): what Motive tracks. dyret needs the rigid bodies' names
//! and ids; marker sets, skeletons, force plates, devices, cameras and assets are checked and
//! passed over.

use super::reader::Reader;
use super::writer::Writer;
use super::{message, NatNetError, Packet, Version};

/// Description type: a marker set.
pub const DESCRIPTION_MARKER_SET: i32 = 0;
/// Description type: a rigid body.
pub const DESCRIPTION_RIGID_BODY: i32 = 1;
/// Description type: a skeleton.
pub const DESCRIPTION_SKELETON: i32 = 2;
/// Description type: a force plate.
pub const DESCRIPTION_FORCE_PLATE: i32 = 3;
/// Description type: a device (NI-DAQ …).
pub const DESCRIPTION_DEVICE: i32 = 4;
/// Description type: a camera.
pub const DESCRIPTION_CAMERA: i32 = 5;
/// Description type: an asset (4.1+).
pub const DESCRIPTION_ASSET: i32 = 6;

/// A rigid body's description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyDescription<'a> {
    /// Its name in Motive (bytes, as sent).
    pub name: &'a [u8],
    /// Streaming id (the frames' [`RigidBody::id`](super::RigidBody::id)).
    pub id: i32,
    /// Parent's id (−1: none).
    pub parent_id: i32,
    /// Offset from the parent, m.
    pub offset: [f32; 3],
    /// Number of markers.
    pub markers: usize,
}

/// One model description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Description<'a> {
    /// A marker set.
    MarkerSet {
        /// Its name.
        name: &'a [u8],
    },
    /// A rigid body.
    RigidBody(RigidBodyDescription<'a>),
    /// A skeleton.
    Skeleton {
        /// Its name.
        name: &'a [u8],
        /// Its id.
        id: i32,
    },
    /// A force plate.
    ForcePlate {
        /// Its id.
        id: i32,
    },
    /// A device.
    Device {
        /// Its id.
        id: i32,
        /// Its name.
        name: &'a [u8],
    },
    /// A camera.
    Camera {
        /// Its name.
        name: &'a [u8],
    },
    /// An asset (4.1+).
    Asset {
        /// Its name.
        name: &'a [u8],
        /// Its id.
        id: i32,
    },
    /// A type this decoder does not know, passed over by its byte size (4.1+).
    Unknown {
        /// Its type.
        kind: i32,
    },
}

fn rigid_body<'a>(r: &mut Reader<'a>, v: Version) -> Result<RigidBodyDescription<'a>, NatNetError> {
    let name = r.cstr("rigid body name")?;
    let id = r.i32("rigid body id")?;
    let parent_id = r.i32("rigid body parent")?;
    let offset = r.f32s("rigid body offset")?;
    if v.at_least(4, 2) {
        r.skip(16, "rigid body rotation")?;
    }
    let markers = r.count(16, "rigid body markers")?;
    r.skip(12 * markers, "rigid body marker positions")?;
    r.skip(4 * markers, "rigid body marker labels")?;
    if v.at_least(4, 0) {
        for _ in 0..markers {
            r.cstr("rigid body marker name")?;
        }
    }
    Ok(RigidBodyDescription {
        name,
        id,
        parent_id,
        offset,
        markers,
    })
}

fn names(r: &mut Reader<'_>, what: &'static str) -> Result<(), NatNetError> {
    let n = r.count(1, what)?;
    for _ in 0..n {
        r.cstr(what)?;
    }
    Ok(())
}

/// One description (its type, 4.1's size, its body).
fn description<'a>(r: &mut Reader<'a>, v: Version) -> Result<Description<'a>, NatNetError> {
    let kind = r.i32("description type")?;
    let size = if v.at_least(4, 1) {
        let declared = r.i32("description size")?;
        Some((declared, r.position()))
    } else {
        None
    };
    let d = match kind {
        DESCRIPTION_MARKER_SET => {
            let name = r.cstr("marker set name")?;
            names(r, "marker set marker names")?;
            Description::MarkerSet { name }
        }
        DESCRIPTION_RIGID_BODY => Description::RigidBody(rigid_body(r, v)?),
        DESCRIPTION_SKELETON => {
            let name = r.cstr("skeleton name")?;
            let id = r.i32("skeleton id")?;
            let bones = r.count(21, "skeleton bones")?;
            for _ in 0..bones {
                rigid_body(r, v)?;
            }
            Description::Skeleton { name, id }
        }
        DESCRIPTION_FORCE_PLATE => {
            let id = r.i32("force plate id")?;
            r.cstr("force plate serial")?;
            // Width, length, origin, the 12 × 12 calibration matrix, the 4 corners, plate type,
            // channel data type.
            r.skip(4 * (2 + 3 + 144 + 12) + 8, "force plate geometry")?;
            names(r, "force plate channels")?;
            Description::ForcePlate { id }
        }
        DESCRIPTION_DEVICE => {
            let id = r.i32("device id")?;
            let name = r.cstr("device name")?;
            r.cstr("device serial")?;
            r.skip(8, "device type")?;
            names(r, "device channels")?;
            Description::Device { id, name }
        }
        DESCRIPTION_CAMERA => {
            let name = r.cstr("camera name")?;
            r.skip(28, "camera pose")?;
            Description::Camera { name }
        }
        DESCRIPTION_ASSET if v.at_least(4, 1) => {
            let name = r.cstr("asset name")?;
            r.i32("asset type")?;
            let id = r.i32("asset id")?;
            let bodies = r.count(21, "asset rigid bodies")?;
            for _ in 0..bodies {
                rigid_body(r, v)?;
            }
            let markers = r.count(23, "asset markers")?;
            for _ in 0..markers {
                r.cstr("asset marker name")?;
                r.skip(4 + 12 + 4 + 2, "asset marker")?;
            }
            Description::Asset { name, id }
        }
        kind => match size {
            Some((declared, _)) => {
                let n = usize::try_from(declared).map_err(|_| NatNetError::BadCount {
                    what: "description size",
                    count: declared,
                })?;
                r.skip(n, "description")?;
                Description::Unknown { kind }
            }
            None => return Err(NatNetError::UnknownDescription { kind }),
        },
    };
    if let Some((declared, start)) = size {
        let actual = r.position() - start;
        if usize::try_from(declared).ok() != Some(actual) {
            return Err(NatNetError::SizeMismatch {
                what: "description",
                declared,
                actual,
            });
        }
    }
    Ok(d)
}

/// The model definitions, checked from end to end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelDefs<'a> {
    body: &'a [u8],
    count: usize,
    version: Version,
}

impl<'a> ModelDefs<'a> {
    /// The definitions in a `NAT_MODELDEF` message.
    ///
    /// # Errors
    /// Another message, or as [`parse`](Self::parse).
    pub fn from_packet(packet: &Packet<'a>, version: Version) -> Result<Self, NatNetError> {
        if packet.id != message::MODEL_DEF {
            return Err(NatNetError::UnexpectedMessage {
                expected: message::MODEL_DEF,
                found: packet.id,
            });
        }
        Self::parse(packet.payload, version)
    }

    /// The definitions in `payload`, streamed at `version`; every description is checked.
    ///
    /// # Errors
    /// A truncated or inconsistent description, an unknown type (before 4.1, where nothing
    /// says its length), bytes after the end, an unsupported version.
    pub fn parse(payload: &'a [u8], version: Version) -> Result<Self, NatNetError> {
        let v = version.check_supported()?;
        let mut r = Reader::new(payload);
        let count = r.count(4, "descriptions")?;
        let start = r.position();
        for _ in 0..count {
            description(&mut r, v)?;
        }
        r.finish()?;
        Ok(Self {
            body: &payload[start..],
            count,
            version: v,
        })
    }

    /// How many descriptions.
    #[must_use]
    pub const fn len(&self) -> usize {
        self.count
    }

    /// Whether there are none.
    #[must_use]
    pub const fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The descriptions, in order.
    #[must_use]
    pub fn descriptions(&self) -> Descriptions<'a> {
        Descriptions {
            r: Reader::new(self.body),
            left: self.count,
            version: self.version,
        }
    }

    /// The streaming id of the rigid body named `name`.
    #[must_use]
    pub fn rigid_body_id(&self, name: &[u8]) -> Option<i32> {
        self.descriptions().find_map(|d| match d {
            Description::RigidBody(b) if b.name == name => Some(b.id),
            _ => None,
        })
    }
}

/// The descriptions of [`ModelDefs`] (checked when they were parsed).
#[derive(Debug, Clone, Copy)]
pub struct Descriptions<'a> {
    r: Reader<'a>,
    left: usize,
    version: Version,
}

impl<'a> Iterator for Descriptions<'a> {
    type Item = Description<'a>;

    fn next(&mut self) -> Option<Description<'a>> {
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        description(&mut self.r, self.version).ok()
    }
}

/// Writes a `NAT_MODELDEF` message of rigid bodies, each with the markers at `markers` (m, in
/// the body's frame), as `version` lays it out, into `out`; returns its length.
///
/// # Errors
/// `out` too small, an unsupported version.
pub fn encode_model_defs(
    bodies: &[RigidBodyDescription<'_>],
    markers: &[[f32; 3]],
    version: Version,
    out: &mut [u8],
) -> Result<usize, NatNetError> {
    let v = version.check_supported()?;
    let mut w = Writer::new(out);
    w.header(message::MODEL_DEF)?;
    w.i32(i32::try_from(bodies.len()).unwrap_or(i32::MAX))?;
    for b in bodies {
        w.i32(DESCRIPTION_RIGID_BODY)?;
        let size = if v.at_least(4, 1) {
            Some(w.reserve_i32()?)
        } else {
            None
        };
        w.cstr(b.name)?;
        w.i32(b.id)?;
        w.i32(b.parent_id)?;
        w.f32s(&b.offset)?;
        if v.at_least(4, 2) {
            w.f32s(&[0.0, 0.0, 0.0, 1.0])?;
        }
        w.i32(i32::try_from(markers.len()).unwrap_or(i32::MAX))?;
        for m in markers {
            w.f32s(m)?;
        }
        for _ in markers {
            w.i32(0)?;
        }
        if v.at_least(4, 0) {
            for i in 0..markers.len() {
                // "Marker1", "Marker2", … (Motive's default names).
                w.bytes(b"Marker")?;
                let n = i + 1;
                if n >= 10 {
                    w.u8(b'0' + u8::try_from(n / 10 % 10).unwrap_or(0))?;
                }
                w.u8(b'0' + u8::try_from(n % 10).unwrap_or(0))?;
                w.u8(0)?;
            }
        }
        if let Some(at) = size {
            w.patch_size(at);
        }
    }
    w.finish_message()
}
