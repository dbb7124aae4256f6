//! Connecting: the client's `NAT_CONNECT` and the server's answer, `NAT_SERVERINFO`.

use super::reader::Reader;
use super::writer::Writer;
use super::{message, NatNetError, Packet, Version};

/// Bytes of a name field.
const NAME_BYTES: usize = 256;
/// Bytes of the sender block (name, application version, NatNet version).
const SENDER_BYTES: usize = NAME_BYTES + 8;

/// The first `NAME_BYTES` bytes up to the first NUL (junk may follow it).
fn name_of(field: &[u8]) -> &[u8] {
    let n = field.iter().position(|&b| b == 0).unwrap_or(field.len());
    &field[..n]
}

/// The server's description: who it is, the NatNet version it streams, its clock and where it
/// sends frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServerInfo<'a> {
    /// The application's name ("Motive").
    pub app_name: &'a [u8],
    /// The application's version.
    pub app_version: [u8; 4],
    /// The NatNet version of its stream.
    pub natnet_version: Version,
    /// Ticks per second of the clock the frames' timestamps count (0: not given).
    pub clock_frequency_hz: u64,
    /// Its data port (0: not given).
    pub data_port: u16,
    /// Whether it streams to a multicast group.
    pub multicast: bool,
    /// The multicast group.
    pub multicast_group: [u8; 4],
}

impl<'a> ServerInfo<'a> {
    /// The description in a `NAT_SERVERINFO` message. Servers before NatNet 3.0 send only the
    /// sender block: the connection fields are then zero.
    ///
    /// # Errors
    /// Another message, or a payload shorter than the sender block.
    pub fn from_packet(packet: &Packet<'a>) -> Result<Self, NatNetError> {
        if packet.id != message::SERVER_INFO {
            return Err(NatNetError::UnexpectedMessage {
                expected: message::SERVER_INFO,
                found: packet.id,
            });
        }
        let mut r = Reader::new(packet.payload);
        let app_name = name_of(r.bytes(NAME_BYTES, "server name")?);
        let app_version = r.u32("application version")?.to_le_bytes();
        let natnet_version = Version::from_bytes(r.u32("NatNet version")?.to_le_bytes());
        let (clock_frequency_hz, data_port, multicast, multicast_group) = if r.remaining() == 0 {
            (0, 0, false, [0; 4])
        } else {
            (
                r.u64("clock frequency")?,
                r.u16("data port")?,
                r.u8("multicast flag")? != 0,
                r.u32("multicast group")?.to_le_bytes(),
            )
        };
        Ok(Self {
            app_name,
            app_version,
            natnet_version,
            clock_frequency_hz,
            data_port,
            multicast,
            multicast_group,
        })
    }
}

/// Writes a `NAT_SERVERINFO` message of `info` into `out`; returns its length.
///
/// # Errors
/// `out` too small, a name longer than 255 bytes.
pub fn encode_server_info(info: &ServerInfo<'_>, out: &mut [u8]) -> Result<usize, NatNetError> {
    if info.app_name.len() >= NAME_BYTES {
        return Err(NatNetError::Oversized {
            len: info.app_name.len(),
            max: NAME_BYTES - 1,
        });
    }
    let mut w = Writer::new(out);
    w.header(message::SERVER_INFO)?;
    w.bytes(info.app_name)?;
    w.zeros(NAME_BYTES - info.app_name.len())?;
    w.bytes(&info.app_version)?;
    w.bytes(&info.natnet_version.to_bytes())?;
    w.u64(info.clock_frequency_hz)?;
    w.u16(info.data_port)?;
    w.u8(u8::from(info.multicast))?;
    w.bytes(&info.multicast_group)?;
    w.finish_message()
}

/// A client's `NAT_CONNECT`: its name and the bitstream version it asks for, where it sent
/// them (older clients send an empty or short request).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectRequest<'a> {
    /// The client's name (empty if not sent).
    pub client_name: &'a [u8],
    /// The NatNet version the client asks the server to stream (`None`: not asked, or
    /// 0.0.0.0 — the server's newest).
    pub requested_version: Option<Version>,
}

impl<'a> ConnectRequest<'a> {
    /// The request in a `NAT_CONNECT` message, of any of the lengths clients send.
    ///
    /// # Errors
    /// Another message.
    pub fn from_packet(packet: &Packet<'a>) -> Result<Self, NatNetError> {
        if packet.id != message::CONNECT {
            return Err(NatNetError::UnexpectedMessage {
                expected: message::CONNECT,
                found: packet.id,
            });
        }
        let p = packet.payload;
        let client_name = name_of(&p[..p.len().min(NAME_BYTES)]);
        let requested_version = p
            .get(SENDER_BYTES + 1..SENDER_BYTES + 5)
            .map(|b| Version::from_bytes([b[0], b[1], b[2], b[3]]))
            .filter(|v| v.major != 0);
        Ok(Self {
            client_name,
            requested_version,
        })
    }
}

/// Writes a `NAT_CONNECT` message into `out` as NatNet 4 clients do: the client's name, its
/// application and NatNet versions (`natnet`), "subscribed data only" off, and the bitstream
/// version it asks for; returns its length.
///
/// # Errors
/// `out` too small, a name longer than 255 bytes.
pub fn encode_connect(
    client_name: &[u8],
    natnet: Version,
    requested: Version,
    out: &mut [u8],
) -> Result<usize, NatNetError> {
    if client_name.len() >= NAME_BYTES {
        return Err(NatNetError::Oversized {
            len: client_name.len(),
            max: NAME_BYTES - 1,
        });
    }
    let mut w = Writer::new(out);
    w.header(message::CONNECT)?;
    w.bytes(client_name)?;
    w.zeros(NAME_BYTES - client_name.len())?;
    w.bytes(&natnet.to_bytes())?;
    w.bytes(&natnet.to_bytes())?;
    w.u8(0)?;
    w.bytes(&requested.to_bytes())?;
    w.zeros(4)?;
    w.finish_message()
}
