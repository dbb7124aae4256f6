//! MTData2 (MID 0x36): a sequence of `XDI u16 BE | size u8 | data` items, decoded into typed values and
//! encoded back. Floats come in four precisions and three coordinate frames; unknown XDIs stay raw.

use core::fmt;

use super::frame::{frame_len, write_frame_with, EncodeError};
use super::mid::MessageId;

/// Bytes of an item header (XDI u16 + size u8).
pub const ITEM_HEADER_LEN: usize = 3;
/// Largest item data (the size field is one byte).
pub const MAX_ITEM_DATA_LEN: usize = 255;

/// An Xsens data identifier: group and type bits, coordinate-frame bits (`& 0xC`), precision bits (`& 0x3`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Xdi(pub u16);

impl Xdi {
    /// Bits that select the data type.
    pub const TYPE_MASK: u16 = 0xF8F0;
    /// Bits that select the coordinate frame.
    pub const FRAME_MASK: u16 = 0x000C;
    /// Bits that select the precision.
    pub const PRECISION_MASK: u16 = 0x0003;
    /// Bits neither type nor format (must be zero for a known item).
    pub const RESERVED_MASK: u16 = 0x0700;

    /// The data-type part (`xdi & 0xF8F0`).
    pub fn type_id(self) -> u16 {
        self.0 & Self::TYPE_MASK
    }

    /// The precision the low two bits select.
    pub fn precision(self) -> Precision {
        Precision::from_bits(self.0)
    }

    /// The coordinate frame bits 2–3 select; `None` for the reserved value 0xC.
    pub fn frame(self) -> Option<CoordinateFrame> {
        CoordinateFrame::from_bits(self.0)
    }

    /// The known data type this XDI carries with a valid format, or `None` (such items stay raw).
    pub fn data_type(self) -> Option<DataType> {
        let ty = DataType::from_type_id(self.type_id())?;
        if self.0 & Self::RESERVED_MASK != 0 {
            return None;
        }
        match ty.layout() {
            Layout::Floats(_) => self.frame().map(|_| ty),
            Layout::Fixed(_) => {
                (self.0 & (Self::FRAME_MASK | Self::PRECISION_MASK) == 0).then_some(ty)
            }
        }
    }
}

impl fmt::Display for Xdi {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:04X}", self.0)
    }
}

/// Number format of a float item.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Precision {
    /// IEEE-754 single, 4 bytes.
    F32,
    /// Fixed point i32 / 2^20, 4 bytes.
    Fp1220,
    /// Fixed point: u32 fraction then i16 integer, 6 bytes.
    Fp1632,
    /// IEEE-754 double, 8 bytes.
    F64,
}

impl Precision {
    /// All precisions.
    pub const ALL: [Precision; 4] = [Self::F32, Self::Fp1220, Self::Fp1632, Self::F64];

    /// From the low two XDI bits.
    pub fn from_bits(xdi: u16) -> Self {
        match xdi & Xdi::PRECISION_MASK {
            0 => Self::F32,
            1 => Self::Fp1220,
            2 => Self::Fp1632,
            _ => Self::F64,
        }
    }

    /// The low two XDI bits.
    pub fn bits(self) -> u16 {
        match self {
            Self::F32 => 0,
            Self::Fp1220 => 1,
            Self::Fp1632 => 2,
            Self::F64 => 3,
        }
    }

    /// Bytes per component.
    pub fn component_len(self) -> usize {
        match self {
            Self::F32 | Self::Fp1220 => 4,
            Self::Fp1632 => 6,
            Self::F64 => 8,
        }
    }

    /// Name for logs and JSON (`f32`, `fp12.20`, `fp16.32`, `f64`).
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::Fp1220 => "fp12.20",
            Self::Fp1632 => "fp16.32",
            Self::F64 => "f64",
        }
    }

    /// Reads one component from the first [`component_len`](Self::component_len) bytes of `b`.
    /// Every value of every precision is exact in an f64.
    pub fn read(self, b: &[u8]) -> Option<f64> {
        Some(match self {
            Self::F32 => f64::from(f32::from_be_bytes(b.get(..4)?.try_into().ok()?)),
            Self::Fp1220 => f64::from(i32::from_be_bytes(b.get(..4)?.try_into().ok()?)) / FP20,
            Self::Fp1632 => {
                let frac = u32::from_be_bytes(b.get(..4)?.try_into().ok()?);
                let int = i16::from_be_bytes(b.get(4..6)?.try_into().ok()?);
                f64::from(int) + f64::from(frac) / FP32
            }
            Self::F64 => f64::from_be_bytes(b.get(..8)?.try_into().ok()?),
        })
    }

    /// Writes one component into the first [`component_len`](Self::component_len) bytes of `out`
    /// (which the caller sized). Fixed-point values round to nearest and saturate at the range ends.
    fn write(self, value: f64, out: &mut [u8]) {
        match self {
            Self::F32 => out[..4].copy_from_slice(&(value as f32).to_be_bytes()),
            // `as` saturates and maps NaN to 0: no panic on any input.
            Self::Fp1220 => out[..4].copy_from_slice(
                &(round_to_i64(value * FP20).clamp(i64::from(i32::MIN), i64::from(i32::MAX))
                    as i32)
                    .to_be_bytes(),
            ),
            Self::Fp1632 => {
                let raw = round_to_i64(value * FP32).clamp(FP1632_MIN, FP1632_MAX);
                out[..4].copy_from_slice(&(raw as u32).to_be_bytes());
                out[4..6].copy_from_slice(&((raw >> 32) as i16).to_be_bytes());
            }
            Self::F64 => out[..8].copy_from_slice(&value.to_be_bytes()),
        }
    }
}

/// Rounds half away from zero without `std` (no `f64::round` in core); `as` saturates and maps NaN to 0.
fn round_to_i64(x: f64) -> i64 {
    let t = x as i64;
    // Exact for |x| < 2^52; beyond that x is already an integer (or saturated).
    let frac = x - t as f64;
    if frac >= 0.5 {
        t.saturating_add(1)
    } else if frac <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    }
}

const FP20: f64 = 1_048_576.0;
const FP32: f64 = 4_294_967_296.0;
const FP1632_MIN: i64 = -(1 << 47);
const FP1632_MAX: i64 = (1 << 47) - 1;

/// Coordinate frame of an orientation/vector item.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CoordinateFrame {
    /// East-North-Up (the default).
    Enu,
    /// North-East-Down.
    Ned,
    /// North-West-Up.
    Nwu,
}

impl CoordinateFrame {
    /// All frames.
    pub const ALL: [CoordinateFrame; 3] = [Self::Enu, Self::Ned, Self::Nwu];

    /// From XDI bits 2–3; `None` for the reserved 0xC.
    pub fn from_bits(xdi: u16) -> Option<Self> {
        match xdi & Xdi::FRAME_MASK {
            0x0 => Some(Self::Enu),
            0x4 => Some(Self::Ned),
            0x8 => Some(Self::Nwu),
            _ => None,
        }
    }

    /// XDI bits 2–3.
    pub fn bits(self) -> u16 {
        match self {
            Self::Enu => 0x0,
            Self::Ned => 0x4,
            Self::Nwu => 0x8,
        }
    }

    /// Name for logs and JSON (`enu`, `ned`, `nwu`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Enu => "enu",
            Self::Ned => "ned",
            Self::Nwu => "nwu",
        }
    }
}

/// How an item's data is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// This many float components, in the XDI's precision.
    Floats(usize),
    /// A fixed number of bytes whatever the precision bits.
    Fixed(usize),
}

macro_rules! data_types {
    ($($(#[$doc:meta])* $variant:ident = $id:literal, $name:literal, $layout:expr;)*) => {
        /// The item types this crate decodes (reference table, plus the GNSS/pressure items Xsens' own
        /// output-configuration example uses).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum DataType {
            $($(#[$doc])* $variant,)*
        }

        impl DataType {
            /// Every known type.
            pub const ALL: &'static [DataType] = &[$(Self::$variant,)*];

            /// The type id (`xdi & 0xF8F0`).
            pub fn type_id(self) -> u16 {
                match self { $(Self::$variant => $id,)* }
            }

            /// The type with this id.
            pub fn from_type_id(id: u16) -> Option<Self> {
                match id { $($id => Some(Self::$variant),)* _ => None }
            }

            /// snake_case name for logs and JSON.
            pub fn name(self) -> &'static str {
                match self { $(Self::$variant => $name,)* }
            }

            /// Data layout.
            pub fn layout(self) -> Layout {
                match self { $(Self::$variant => $layout,)* }
            }
        }
    };
}

data_types! {
    /// Temperature, °C.
    Temperature = 0x0810, "temperature", Layout::Floats(1);
    /// UTC time (ns u32, year u16, month, day, hour, minute, second, flags).
    UtcTime = 0x1010, "utc_time", Layout::Fixed(12);
    /// Packet counter, u16, wraps.
    PacketCounter = 0x1020, "packet_counter", Layout::Fixed(2);
    /// Sample time in 10 kHz ticks, u32, wraps.
    SampleTimeFine = 0x1060, "sample_time_fine", Layout::Fixed(4);
    /// Sample time in whole seconds, u32.
    SampleTimeCoarse = 0x1070, "sample_time_coarse", Layout::Fixed(4);
    /// Orientation quaternion q0 q1 q2 q3.
    Quaternion = 0x2010, "quaternion", Layout::Floats(4);
    /// Orientation as a 3×3 rotation matrix (9 values, in wire order).
    RotationMatrix = 0x2020, "rotation_matrix", Layout::Floats(9);
    /// Roll, pitch, yaw in degrees.
    EulerAngles = 0x2030, "euler_angles", Layout::Floats(3);
    /// Barometric pressure, Pa (u32).
    BaroPressure = 0x3010, "baro_pressure", Layout::Fixed(4);
    /// Velocity increment, m/s.
    DeltaV = 0x4010, "delta_v", Layout::Floats(3);
    /// Acceleration including gravity, m/s².
    Acceleration = 0x4020, "acceleration", Layout::Floats(3);
    /// Acceleration with gravity removed, m/s².
    FreeAcceleration = 0x4030, "free_acceleration", Layout::Floats(3);
    /// Altitude above the WGS-84 ellipsoid, m.
    AltitudeEllipsoid = 0x5020, "altitude_ellipsoid", Layout::Floats(1);
    /// Position in Earth-centred Earth-fixed coordinates, m.
    PositionEcef = 0x5030, "position_ecef", Layout::Floats(3);
    /// Latitude and longitude, degrees.
    LatLon = 0x5040, "lat_lon", Layout::Floats(2);
    /// Rate of turn, rad/s.
    RateOfTurn = 0x8020, "rate_of_turn", Layout::Floats(3);
    /// Orientation increment quaternion.
    DeltaQ = 0x8030, "delta_q", Layout::Floats(4);
    /// Magnetic field, arbitrary units (normalised to the calibration field).
    MagneticField = 0xC020, "magnetic_field", Layout::Floats(3);
    /// Velocity, m/s.
    VelocityXyz = 0xD010, "velocity_xyz", Layout::Floats(3);
    /// Status byte (low byte of the status word).
    StatusByte = 0xE010, "status_byte", Layout::Fixed(1);
    /// Status word, u32 (0x2 orientation valid, 0x80000 clipping).
    StatusWord = 0xE020, "status_word", Layout::Fixed(4);
}

impl DataType {
    /// Data bytes of this type at `precision`.
    pub fn data_len(self, precision: Precision) -> usize {
        match self.layout() {
            Layout::Floats(n) => n * precision.component_len(),
            Layout::Fixed(n) => n,
        }
    }
}

/// Float components of an item with their wire format.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floats<const K: usize> {
    /// Values (exact for every precision).
    pub values: [f64; K],
    /// Wire precision.
    pub precision: Precision,
    /// Coordinate frame.
    pub frame: CoordinateFrame,
}

impl<const K: usize> Floats<K> {
    /// Components in the given precision and frame.
    pub fn new(values: [f64; K], precision: Precision, frame: CoordinateFrame) -> Self {
        Self {
            values,
            precision,
            frame,
        }
    }

    /// f32 components in ENU, the device default.
    pub fn f32_enu(values: [f64; K]) -> Self {
        Self::new(values, Precision::F32, CoordinateFrame::Enu)
    }
}

/// UTC time item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UtcTime {
    /// Nanoseconds within the second.
    pub nanoseconds: u32,
    /// Year.
    pub year: u16,
    /// Month 1–12.
    pub month: u8,
    /// Day 1–31.
    pub day: u8,
    /// Hour 0–23.
    pub hour: u8,
    /// Minute 0–59.
    pub minute: u8,
    /// Second 0–59.
    pub second: u8,
    /// Validity flags.
    pub flags: u8,
}

/// One decoded MTData2 item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Item<'a> {
    /// Temperature, °C.
    Temperature(Floats<1>),
    /// UTC time.
    UtcTime(UtcTime),
    /// Packet counter (wraps at 65536).
    PacketCounter(u16),
    /// Sample time, 10 kHz ticks (wraps).
    SampleTimeFine(u32),
    /// Sample time, seconds.
    SampleTimeCoarse(u32),
    /// Orientation quaternion q0 q1 q2 q3.
    Quaternion(Floats<4>),
    /// Rotation matrix, 9 values in wire order.
    RotationMatrix(Floats<9>),
    /// Roll, pitch, yaw, degrees.
    EulerAngles(Floats<3>),
    /// Barometric pressure, Pa.
    BaroPressure(u32),
    /// Velocity increment, m/s.
    DeltaV(Floats<3>),
    /// Acceleration including gravity, m/s².
    Acceleration(Floats<3>),
    /// Free acceleration, m/s².
    FreeAcceleration(Floats<3>),
    /// Altitude above the ellipsoid, m.
    AltitudeEllipsoid(Floats<1>),
    /// ECEF position, m.
    PositionEcef(Floats<3>),
    /// Latitude, longitude, degrees.
    LatLon(Floats<2>),
    /// Rate of turn, rad/s.
    RateOfTurn(Floats<3>),
    /// Orientation increment.
    DeltaQ(Floats<4>),
    /// Magnetic field, a.u.
    MagneticField(Floats<3>),
    /// Velocity, m/s.
    VelocityXyz(Floats<3>),
    /// Status byte.
    StatusByte(u8),
    /// Status word.
    StatusWord(u32),
    /// An item of unknown type (or unknown format bits), preserved as received.
    Raw {
        /// Its identifier.
        xdi: Xdi,
        /// Its data.
        data: &'a [u8],
    },
}

/// A borrowed, type-independent view of an item's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ItemValue<'v> {
    /// Float components.
    Floats {
        /// Values.
        values: &'v [f64],
        /// Wire precision.
        precision: Precision,
        /// Coordinate frame.
        frame: CoordinateFrame,
    },
    /// An unsigned integer (counter, time, status, pressure).
    Unsigned(u64),
    /// UTC time.
    UtcTime(UtcTime),
    /// Raw bytes of an unknown item.
    Raw(&'v [u8]),
}

/// Why a known item could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemError {
    /// The size field does not match the type and precision.
    BadSize {
        /// The item's identifier.
        xdi: Xdi,
        /// Bytes the type needs.
        expected: usize,
        /// Bytes received.
        received: usize,
    },
}

impl fmt::Display for ItemError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadSize {
                xdi,
                expected,
                received,
            } => write!(f, "item {xdi}: size {received}, expected {expected}"),
        }
    }
}

macro_rules! floats_item {
    ($data:expr, $p:expr, $f:expr, $k:literal, $variant:ident) => {{
        let mut values = [0.0; $k];
        let step = $p.component_len();
        for (i, v) in values.iter_mut().enumerate() {
            *v = $p.read(&$data[i * step..]).unwrap_or(f64::NAN);
        }
        Item::$variant(Floats::new(values, $p, $f))
    }};
}

fn be_u32(d: &[u8]) -> u32 {
    u32::from_be_bytes([d[0], d[1], d[2], d[3]])
}

impl<'a> Item<'a> {
    /// Decodes one item. Unknown types and unknown format bits give [`Item::Raw`]; a known type with the
    /// wrong size is an error.
    pub fn decode(xdi: Xdi, data: &'a [u8]) -> Result<Self, ItemError> {
        let Some(ty) = xdi.data_type() else {
            return Ok(Item::Raw { xdi, data });
        };
        let p = xdi.precision();
        let expected = ty.data_len(p);
        if data.len() != expected {
            return Err(ItemError::BadSize {
                xdi,
                expected,
                received: data.len(),
            });
        }
        // `data_type()` returned Some, so a float type has a valid frame.
        let f = xdi.frame().unwrap_or(CoordinateFrame::Enu);
        let d = data;
        Ok(match ty {
            DataType::Temperature => floats_item!(d, p, f, 1, Temperature),
            DataType::UtcTime => Item::UtcTime(UtcTime {
                nanoseconds: be_u32(d),
                year: u16::from_be_bytes([d[4], d[5]]),
                month: d[6],
                day: d[7],
                hour: d[8],
                minute: d[9],
                second: d[10],
                flags: d[11],
            }),
            DataType::PacketCounter => Item::PacketCounter(u16::from_be_bytes([d[0], d[1]])),
            DataType::SampleTimeFine => Item::SampleTimeFine(be_u32(d)),
            DataType::SampleTimeCoarse => Item::SampleTimeCoarse(be_u32(d)),
            DataType::Quaternion => floats_item!(d, p, f, 4, Quaternion),
            DataType::RotationMatrix => floats_item!(d, p, f, 9, RotationMatrix),
            DataType::EulerAngles => floats_item!(d, p, f, 3, EulerAngles),
            DataType::BaroPressure => Item::BaroPressure(be_u32(d)),
            DataType::DeltaV => floats_item!(d, p, f, 3, DeltaV),
            DataType::Acceleration => floats_item!(d, p, f, 3, Acceleration),
            DataType::FreeAcceleration => floats_item!(d, p, f, 3, FreeAcceleration),
            DataType::AltitudeEllipsoid => floats_item!(d, p, f, 1, AltitudeEllipsoid),
            DataType::PositionEcef => floats_item!(d, p, f, 3, PositionEcef),
            DataType::LatLon => floats_item!(d, p, f, 2, LatLon),
            DataType::RateOfTurn => floats_item!(d, p, f, 3, RateOfTurn),
            DataType::DeltaQ => floats_item!(d, p, f, 4, DeltaQ),
            DataType::MagneticField => floats_item!(d, p, f, 3, MagneticField),
            DataType::VelocityXyz => floats_item!(d, p, f, 3, VelocityXyz),
            DataType::StatusByte => Item::StatusByte(d[0]),
            DataType::StatusWord => Item::StatusWord(be_u32(d)),
        })
    }

    /// The item's known type, `None` for [`Item::Raw`].
    pub fn data_type(&self) -> Option<DataType> {
        Some(match self {
            Self::Temperature(_) => DataType::Temperature,
            Self::UtcTime(_) => DataType::UtcTime,
            Self::PacketCounter(_) => DataType::PacketCounter,
            Self::SampleTimeFine(_) => DataType::SampleTimeFine,
            Self::SampleTimeCoarse(_) => DataType::SampleTimeCoarse,
            Self::Quaternion(_) => DataType::Quaternion,
            Self::RotationMatrix(_) => DataType::RotationMatrix,
            Self::EulerAngles(_) => DataType::EulerAngles,
            Self::BaroPressure(_) => DataType::BaroPressure,
            Self::DeltaV(_) => DataType::DeltaV,
            Self::Acceleration(_) => DataType::Acceleration,
            Self::FreeAcceleration(_) => DataType::FreeAcceleration,
            Self::AltitudeEllipsoid(_) => DataType::AltitudeEllipsoid,
            Self::PositionEcef(_) => DataType::PositionEcef,
            Self::LatLon(_) => DataType::LatLon,
            Self::RateOfTurn(_) => DataType::RateOfTurn,
            Self::DeltaQ(_) => DataType::DeltaQ,
            Self::MagneticField(_) => DataType::MagneticField,
            Self::VelocityXyz(_) => DataType::VelocityXyz,
            Self::StatusByte(_) => DataType::StatusByte,
            Self::StatusWord(_) => DataType::StatusWord,
            Self::Raw { .. } => return None,
        })
    }

    /// A type-independent view of the value.
    pub fn value(&self) -> ItemValue<'_> {
        fn fl<const K: usize>(f: &Floats<K>) -> ItemValue<'_> {
            ItemValue::Floats {
                values: &f.values,
                precision: f.precision,
                frame: f.frame,
            }
        }
        match self {
            Self::Temperature(f) | Self::AltitudeEllipsoid(f) => fl(f),
            Self::LatLon(f) => fl(f),
            Self::EulerAngles(f)
            | Self::DeltaV(f)
            | Self::Acceleration(f)
            | Self::FreeAcceleration(f)
            | Self::PositionEcef(f)
            | Self::RateOfTurn(f)
            | Self::MagneticField(f)
            | Self::VelocityXyz(f) => fl(f),
            Self::Quaternion(f) | Self::DeltaQ(f) => fl(f),
            Self::RotationMatrix(f) => fl(f),
            Self::UtcTime(t) => ItemValue::UtcTime(*t),
            Self::PacketCounter(v) => ItemValue::Unsigned(u64::from(*v)),
            Self::SampleTimeFine(v)
            | Self::SampleTimeCoarse(v)
            | Self::BaroPressure(v)
            | Self::StatusWord(v) => ItemValue::Unsigned(u64::from(*v)),
            Self::StatusByte(v) => ItemValue::Unsigned(u64::from(*v)),
            Self::Raw { data, .. } => ItemValue::Raw(data),
        }
    }

    /// The identifier this item is encoded with.
    pub fn xdi(&self) -> Xdi {
        match (self.data_type(), self.value()) {
            (
                Some(ty),
                ItemValue::Floats {
                    precision, frame, ..
                },
            ) => Xdi(ty.type_id() | frame.bits() | precision.bits()),
            (Some(ty), _) => Xdi(ty.type_id()),
            (None, _) => match self {
                Self::Raw { xdi, .. } => *xdi,
                // data_type() is None only for Raw.
                _ => Xdi(0),
            },
        }
    }

    /// Data bytes (without the 3-byte item header).
    pub fn data_len(&self) -> usize {
        match (self.data_type(), self.value()) {
            (Some(ty), ItemValue::Floats { precision, .. }) => ty.data_len(precision),
            (Some(ty), _) => ty.data_len(Precision::F32),
            (None, ItemValue::Raw(d)) => d.len(),
            (None, _) => 0,
        }
    }

    /// Bytes this item takes in an MTData2 payload.
    pub fn encoded_len(&self) -> usize {
        ITEM_HEADER_LEN + self.data_len()
    }

    /// Writes `XDI | size | data` into `out`; returns the bytes written.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        let data_len = self.data_len();
        if data_len > MAX_ITEM_DATA_LEN {
            return Err(EncodeError::InvalidField);
        }
        let total = ITEM_HEADER_LEN + data_len;
        if out.len() < total {
            return Err(EncodeError::BufferTooSmall {
                needed: total,
                available: out.len(),
            });
        }
        out[..2].copy_from_slice(&self.xdi().0.to_be_bytes());
        out[2] = data_len as u8;
        let d = &mut out[ITEM_HEADER_LEN..total];
        match self.value() {
            ItemValue::Floats {
                values, precision, ..
            } => {
                let step = precision.component_len();
                for (i, v) in values.iter().enumerate() {
                    precision.write(*v, &mut d[i * step..]);
                }
            }
            ItemValue::Unsigned(v) => {
                let bytes = v.to_be_bytes();
                d.copy_from_slice(&bytes[8 - data_len..]);
            }
            ItemValue::UtcTime(t) => {
                d[..4].copy_from_slice(&t.nanoseconds.to_be_bytes());
                d[4..6].copy_from_slice(&t.year.to_be_bytes());
                d[6..].copy_from_slice(&[t.month, t.day, t.hour, t.minute, t.second, t.flags]);
            }
            ItemValue::Raw(data) => d.copy_from_slice(data),
        }
        Ok(total)
    }
}

/// An item as it sits in the payload: identifier and data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawItem<'a> {
    /// Offset of the item header within the payload.
    pub offset: usize,
    /// Identifier.
    pub xdi: Xdi,
    /// Data bytes.
    pub data: &'a [u8],
}

impl<'a> RawItem<'a> {
    /// Decodes the item.
    pub fn decode(&self) -> Result<Item<'a>, ItemError> {
        Item::decode(self.xdi, self.data)
    }
}

/// Why an MTData2 payload is malformed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MtData2Error {
    /// An item header or its data runs past the end of the payload.
    TruncatedItem {
        /// Offset of the item header within the payload.
        offset: usize,
    },
}

impl fmt::Display for MtData2Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TruncatedItem { offset } => write!(f, "MTData2 item at {offset} is truncated"),
        }
    }
}

/// An MTData2 payload whose item chain has been checked to end exactly at the payload's end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MtData2<'a> {
    payload: &'a [u8],
}

impl<'a> MtData2<'a> {
    /// Checks the item chain of `payload`.
    pub fn parse(payload: &'a [u8]) -> Result<Self, MtData2Error> {
        let mut at = 0;
        while at < payload.len() {
            let Some(&size) = payload.get(at + 2) else {
                return Err(MtData2Error::TruncatedItem { offset: at });
            };
            let next = at + ITEM_HEADER_LEN + usize::from(size);
            if next > payload.len() {
                return Err(MtData2Error::TruncatedItem { offset: at });
            }
            at = next;
        }
        Ok(Self { payload })
    }

    /// The payload bytes.
    pub fn payload(&self) -> &'a [u8] {
        self.payload
    }

    /// Items as identifier + data.
    pub fn raw_items(&self) -> RawItems<'a> {
        RawItems {
            payload: self.payload,
            at: 0,
        }
    }

    /// Decoded items.
    pub fn items(&self) -> impl Iterator<Item = Result<Item<'a>, ItemError>> + 'a {
        self.raw_items().map(|raw| raw.decode())
    }
}

/// Iterator over the items of a checked MTData2 payload.
#[derive(Debug, Clone)]
pub struct RawItems<'a> {
    payload: &'a [u8],
    at: usize,
}

impl<'a> Iterator for RawItems<'a> {
    type Item = RawItem<'a>;

    fn next(&mut self) -> Option<RawItem<'a>> {
        let at = self.at;
        let header = self.payload.get(at..at + ITEM_HEADER_LEN)?;
        let end = at + ITEM_HEADER_LEN + usize::from(header[2]);
        let data = self.payload.get(at + ITEM_HEADER_LEN..end)?;
        self.at = end;
        Some(RawItem {
            offset: at,
            xdi: Xdi(u16::from_be_bytes([header[0], header[1]])),
            data,
        })
    }
}

/// Payload length of an MTData2 message carrying `items`.
pub fn mtdata2_payload_len(items: &[Item<'_>]) -> usize {
    items.iter().map(Item::encoded_len).sum()
}

/// Writes the items as an MTData2 payload into `out`; returns the bytes written.
pub fn encode_mtdata2_payload(items: &[Item<'_>], out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut at = 0;
    for item in items {
        let rest = out.get_mut(at..).unwrap_or_default();
        at += item.encode(rest).map_err(|e| match e {
            EncodeError::BufferTooSmall { .. } => EncodeError::BufferTooSmall {
                needed: mtdata2_payload_len(items),
                available: out.len(),
            },
            other => other,
        })?;
    }
    Ok(at)
}

/// Encodes a whole MTData2 frame (MID 0x36) carrying `items` into `out`; returns the frame length.
pub fn encode_mtdata2(items: &[Item<'_>], out: &mut [u8]) -> Result<usize, EncodeError> {
    if items.iter().any(|i| i.data_len() > MAX_ITEM_DATA_LEN) {
        return Err(EncodeError::InvalidField);
    }
    let payload_len = mtdata2_payload_len(items);
    let needed = frame_len(payload_len);
    if payload_len <= super::frame::MAX_PAYLOAD_LEN && out.len() < needed {
        return Err(EncodeError::BufferTooSmall {
            needed,
            available: out.len(),
        });
    }
    write_frame_with(MessageId::MT_DATA2.0, payload_len, out, |dst| {
        // Sized exactly above and every item is encodable, so this cannot fail.
        let _ = encode_mtdata2_payload(items, dst);
    })
}
