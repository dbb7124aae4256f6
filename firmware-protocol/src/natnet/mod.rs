//! NatNet, the protocol OptiTrack's Motive streams motion capture with: its packets, the server
//! description, the model definitions and the frames of data, versions 3.0 to 4.x.
//!
//! Every datagram is one message: a little-endian `u16` message id, a `u16` payload length, the
//! payload. Decoders here take the datagram's bytes and give borrowed views (no copy, no
//! allocation); encoders write into a caller's buffer (for an emulated server and for tests). A
//! client speaks on Motive's command port (connect, model definitions, keep-alive) and receives
//! frames on the data port (multicast) or on its command socket (unicast).
//!
//! The layout of a message depends on the NatNet version the server streams (its server info
//! says which): 4.0 adds marker names to the rigid body descriptions; 4.1 adds a byte count to
//! every frame section and model description, an asset section and precision timestamps; 4.2
//! adds a rotation to the rigid body descriptions. Versions before 3.0 (rigid bodies with their
//! markers inline) and from 5.0 on are refused as [`NatNetError::UnsupportedVersion`].

mod error;
mod frame;
mod model;
mod reader;
mod server;
mod writer;

pub use error::NatNetError;
pub use frame::{
    encode_frame, FrameContent, FrameOfData, RigidBodies, RigidBody, FRAME_MODELS_CHANGED,
    FRAME_RECORDING, RIGID_BODY_TRACKED,
};
pub use model::{
    encode_model_defs, Description, Descriptions, ModelDefs, RigidBodyDescription,
    DESCRIPTION_ASSET, DESCRIPTION_CAMERA, DESCRIPTION_DEVICE, DESCRIPTION_FORCE_PLATE,
    DESCRIPTION_MARKER_SET, DESCRIPTION_RIGID_BODY, DESCRIPTION_SKELETON,
};
pub use reader::Reader;
pub use server::{encode_connect, encode_server_info, ConnectRequest, ServerInfo};
pub use writer::Writer;

/// Motive's command port.
pub const COMMAND_PORT: u16 = 1510;
/// Motive's data port.
pub const DATA_PORT: u16 = 1511;
/// Motive's default multicast group, 239.255.42.99.
pub const MULTICAST_GROUP: [u8; 4] = [239, 255, 42, 99];
/// The largest datagram: the largest UDP payload over IPv4.
pub const MAX_DATAGRAM: usize = 65_507;
/// Bytes of the message header (id, length).
pub const HEADER_LEN: usize = 4;

/// Message ids.
pub mod message {
    /// Client → server: connect (ping).
    pub const CONNECT: u16 = 0;
    /// Server → client: the server's description.
    pub const SERVER_INFO: u16 = 1;
    /// Client → server: a text command.
    pub const REQUEST: u16 = 2;
    /// Server → client: a command's answer.
    pub const RESPONSE: u16 = 3;
    /// Client → server: ask for the model definitions.
    pub const REQUEST_MODEL_DEF: u16 = 4;
    /// Server → client: the model definitions.
    pub const MODEL_DEF: u16 = 5;
    /// Client → server: ask for one frame.
    pub const REQUEST_FRAME_OF_DATA: u16 = 6;
    /// Server → client: a frame of data.
    pub const FRAME_OF_DATA: u16 = 7;
    /// Server → client: a text message.
    pub const MESSAGE_STRING: u16 = 8;
    /// Client → server: disconnect.
    pub const DISCONNECT: u16 = 9;
    /// Client → server: still here (unicast).
    pub const KEEP_ALIVE: u16 = 10;
    /// Server → client: the request was not understood.
    pub const UNRECOGNIZED_REQUEST: u16 = 100;
}

/// A NatNet (bitstream) version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Version {
    /// Major.
    pub major: u8,
    /// Minor.
    pub minor: u8,
    /// Build.
    pub build: u8,
    /// Revision.
    pub revision: u8,
}

impl Version {
    /// `major.minor.0.0`.
    #[must_use]
    pub const fn new(major: u8, minor: u8) -> Self {
        Self {
            major,
            minor,
            build: 0,
            revision: 0,
        }
    }

    /// From the four bytes of the wire (major first).
    #[must_use]
    pub const fn from_bytes(b: [u8; 4]) -> Self {
        Self {
            major: b[0],
            minor: b[1],
            build: b[2],
            revision: b[3],
        }
    }

    /// The four bytes of the wire.
    #[must_use]
    pub const fn to_bytes(self) -> [u8; 4] {
        [self.major, self.minor, self.build, self.revision]
    }

    /// Whether this is `major.minor` or later.
    #[must_use]
    pub const fn at_least(self, major: u8, minor: u8) -> bool {
        self.major > major || (self.major == major && self.minor >= minor)
    }

    /// Whether the decoders here read this version (3.0 to 4.x).
    ///
    /// # Errors
    /// [`NatNetError::UnsupportedVersion`] otherwise.
    pub const fn check_supported(self) -> Result<Self, NatNetError> {
        if self.major == 3 || self.major == 4 {
            Ok(self)
        } else {
            Err(NatNetError::UnsupportedVersion {
                major: self.major,
                minor: self.minor,
            })
        }
    }
}

/// One message: its id and payload (borrowed from the datagram).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet<'a> {
    /// The message id (see [`message`]).
    pub id: u16,
    /// The payload, as long as the header says.
    pub payload: &'a [u8],
}

impl<'a> Packet<'a> {
    /// The message in `datagram`. Bytes after the declared payload are ignored (some clients
    /// append a NUL to an empty request).
    ///
    /// # Errors
    /// A datagram shorter than its header or its declared payload, or longer than any UDP
    /// datagram.
    pub fn parse(datagram: &'a [u8]) -> Result<Self, NatNetError> {
        if datagram.len() > MAX_DATAGRAM {
            return Err(NatNetError::Oversized {
                len: datagram.len(),
                max: MAX_DATAGRAM,
            });
        }
        let mut r = Reader::new(datagram);
        let id = r.u16("message id")?;
        let len = usize::from(r.u16("payload length")?);
        let payload = r.bytes(len, "payload")?;
        Ok(Self { id, payload })
    }

    /// Writes a message with `id` and `payload` into `out`; returns its length.
    ///
    /// # Errors
    /// `out` too small, or a payload longer than a datagram holds.
    pub fn encode(id: u16, payload: &[u8], out: &mut [u8]) -> Result<usize, NatNetError> {
        let mut w = Writer::new(out);
        w.header(id)?;
        w.bytes(payload)?;
        w.finish_message()
    }
}
