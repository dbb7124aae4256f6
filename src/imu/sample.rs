//! Samples assembled from MTData2 messages: sensor time unwrapped from SampleTimeFine, gaps from
//! PacketCounter, fields held across messages that do not carry them.

use dyret_firmware_protocol::xbus::{CoordinateFrame, Item, MtData2};

/// SampleTimeFine ticks per second.
pub const TICKS_PER_S: u64 = 10_000;
/// StatusWord bit: orientation valid (the filter has settled).
pub const STATUS_ORIENTATION_VALID: u32 = 0x2;
/// StatusWord bit: an inertial value clipped.
pub const STATUS_CLIPPING: u32 = 0x8_0000;

/// Which fields an [`ImuSample`] got from the message(s) of its instant (the others are held from
/// earlier messages: items at lower rates arrive in fewer messages).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Fresh(u8);

impl Fresh {
    /// PacketCounter.
    pub const PACKET_COUNTER: Fresh = Fresh(1);
    /// SampleTimeFine.
    pub const SAMPLE_TIME: Fresh = Fresh(2);
    /// Quaternion (or Euler angles).
    pub const ORIENTATION: Fresh = Fresh(4);
    /// Acceleration.
    pub const ACCELERATION: Fresh = Fresh(8);
    /// Rate of turn.
    pub const RATE_OF_TURN: Fresh = Fresh(16);
    /// StatusWord (or StatusByte).
    pub const STATUS: Fresh = Fresh(32);

    /// Whether every flag of `other` is set.
    pub fn contains(self, other: Fresh) -> bool {
        self.0 & other.0 == other.0
    }

    /// Whether no flag is set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    fn insert(&mut self, other: Fresh) {
        self.0 |= other.0;
    }
}

/// One IMU sample: an output instant of the device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Sensor time in 10 kHz ticks since the driver started measuring, unwrapped (monotonic).
    pub sample_time_ticks: u64,
    /// The same in seconds.
    pub sensor_time_s: f64,
    /// The raw SampleTimeFine (wraps after about 4.97 days).
    pub sample_time_fine: u32,
    /// The device's PacketCounter (wraps at 65536).
    pub packet_counter: u16,
    /// Samples lost just before this one (PacketCounter gap; 0 when the message had no counter).
    pub dropped_before: u32,
    /// Orientation quaternion (w, x, y, z) in [`frame`](Self::frame).
    pub quaternion: [f64; 4],
    /// Roll about x, rad (ZYX convention, from the quaternion).
    pub roll_rad: f64,
    /// Pitch about y, rad.
    pub pitch_rad: f64,
    /// Yaw about z, rad.
    pub yaw_rad: f64,
    /// Acceleration including gravity in the sensor frame, m/s² (level at rest: (0, 0, +9.81) in ENU).
    pub acceleration_m_s2: [f64; 3],
    /// Rate of turn in the sensor frame, rad/s.
    pub rate_of_turn_rad_s: [f64; 3],
    /// StatusWord bit 0x2: the orientation filter has settled.
    pub orientation_valid: bool,
    /// The whole StatusWord (or the StatusByte widened).
    pub status_word: u32,
    /// Coordinate frame of the orientation and vectors (from their XDIs).
    pub frame: CoordinateFrame,
    /// Which fields came with this instant's message(s).
    pub fresh: Fresh,
}

impl Default for ImuSample {
    fn default() -> Self {
        Self {
            sample_time_ticks: 0,
            sensor_time_s: 0.0,
            sample_time_fine: 0,
            packet_counter: 0,
            dropped_before: 0,
            quaternion: [1.0, 0.0, 0.0, 0.0],
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: 0.0,
            acceleration_m_s2: [0.0; 3],
            rate_of_turn_rad_s: [0.0; 3],
            orientation_valid: false,
            status_word: 0,
            frame: CoordinateFrame::Enu,
            fresh: Fresh::default(),
        }
    }
}

/// What [`SampleAssembler::push`] made of a message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Assembled {
    /// A new instant.
    New(ImuSample),
    /// More items of the instant of the previous sample (same SampleTimeFine, or same PacketCounter
    /// when there is no time): the updated previous sample.
    SameInstant(ImuSample),
}

/// Turns MTData2 messages into [`ImuSample`]s. Pure: no I/O, no clock.
#[derive(Debug, Clone, Default)]
pub struct SampleAssembler {
    held: ImuSample,
    last_stf: Option<u32>,
    last_counter: Option<u16>,
    started: bool,
    /// Messages whose SampleTimeFine went backwards (kept monotonic; counted).
    pub time_steps_back: u64,
    /// Items that failed to decode (wrong size) and were skipped.
    pub bad_items: u64,
    /// Samples lost, from PacketCounter gaps.
    pub dropped: u64,
}

impl SampleAssembler {
    /// An assembler with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// The device rebooted while measuring: its SampleTimeFine and PacketCounter restart. Sensor time
    /// stays monotonic (it continues from the last value, not counting the reboot gap); the first
    /// counter after the reboot reports no gap.
    pub fn reanchor(&mut self) {
        self.last_stf = None;
        self.last_counter = None;
        self.started = false;
    }

    /// Forget everything (a new measurement session: sensor time starts again at 0).
    pub fn restart(&mut self) {
        self.held = ImuSample::default();
        self.last_stf = None;
        self.last_counter = None;
        self.started = false;
    }

    /// Adds one message.
    pub fn push(&mut self, data: &MtData2<'_>) -> Assembled {
        let mut counter = None;
        let mut stf = None;
        let mut quat = None;
        let mut euler_deg = None;
        let mut acc = None;
        let mut rot = None;
        let mut status = None;
        let mut frame = None;
        for item in data.items() {
            match item {
                Ok(Item::PacketCounter(c)) => counter = Some(c),
                Ok(Item::SampleTimeFine(t)) => stf = Some(t),
                Ok(Item::Quaternion(q)) => {
                    frame = Some(q.frame);
                    quat = Some(q.values);
                }
                Ok(Item::EulerAngles(e)) => {
                    frame = Some(e.frame);
                    euler_deg = Some(e.values);
                }
                Ok(Item::Acceleration(a)) => {
                    frame = Some(a.frame);
                    acc = Some(a.values);
                }
                Ok(Item::RateOfTurn(r)) => {
                    frame = Some(r.frame);
                    rot = Some(r.values);
                }
                Ok(Item::StatusWord(s)) => status = Some(s),
                Ok(Item::StatusByte(s)) if status.is_none() => status = Some(u32::from(s)),
                Ok(_) => {}
                Err(_) => self.bad_items += 1,
            }
        }

        let same_instant = self.started
            && match (stf, counter) {
                (Some(t), _) => self.last_stf == Some(t),
                (None, Some(c)) => self.last_counter == Some(c),
                (None, None) => false,
            };
        let s = &mut self.held;
        if !same_instant {
            s.fresh = Fresh::default();
            s.dropped_before = 0;
        }
        if let Some(t) = stf {
            if let Some(last) = self.last_stf {
                let delta = t.wrapping_sub(last);
                if delta < 1 << 31 {
                    s.sample_time_ticks += u64::from(delta);
                } else {
                    // Backwards (or a jump of more than 2.5 days): keep the time monotonic.
                    self.time_steps_back += 1;
                }
            }
            s.sample_time_fine = t;
            s.sensor_time_s = s.sample_time_ticks as f64 / TICKS_PER_S as f64;
            self.last_stf = Some(t);
            s.fresh.insert(Fresh::SAMPLE_TIME);
        }
        if let Some(c) = counter {
            if !same_instant {
                if let Some(last) = self.last_counter {
                    let gap = u32::from(c.wrapping_sub(last).wrapping_sub(1));
                    s.dropped_before = gap;
                    self.dropped += u64::from(gap);
                }
            }
            s.packet_counter = c;
            self.last_counter = Some(c);
            s.fresh.insert(Fresh::PACKET_COUNTER);
        }
        if let Some(f) = frame {
            s.frame = f;
        }
        if let Some(q) = quat {
            s.quaternion = q;
            [s.roll_rad, s.pitch_rad, s.yaw_rad] = euler_rad(q);
            s.fresh.insert(Fresh::ORIENTATION);
        } else if let Some(e) = euler_deg {
            [s.roll_rad, s.pitch_rad, s.yaw_rad] = e.map(f64::to_radians);
            s.quaternion = quat_from_euler(s.roll_rad, s.pitch_rad, s.yaw_rad);
            s.fresh.insert(Fresh::ORIENTATION);
        }
        if let Some(a) = acc {
            s.acceleration_m_s2 = a;
            s.fresh.insert(Fresh::ACCELERATION);
        }
        if let Some(r) = rot {
            s.rate_of_turn_rad_s = r;
            s.fresh.insert(Fresh::RATE_OF_TURN);
        }
        if let Some(w) = status {
            s.status_word = w;
            s.orientation_valid = w & STATUS_ORIENTATION_VALID != 0;
            s.fresh.insert(Fresh::STATUS);
        }
        self.started = true;
        if same_instant {
            Assembled::SameInstant(*s)
        } else {
            Assembled::New(*s)
        }
    }
}

/// Roll, pitch, yaw (rad), ZYX convention, of a quaternion (w, x, y, z).
pub fn euler_rad(q: [f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}

/// The quaternion (w, x, y, z) of ZYX Euler angles.
pub fn quat_from_euler(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use dyret_firmware_protocol::xbus::{encode_mtdata2, Floats, Frame};

    fn push(asm: &mut SampleAssembler, items: &[Item<'_>]) -> Assembled {
        let mut buf = [0u8; 512];
        let n = encode_mtdata2(items, &mut buf).unwrap();
        let frame = Frame::parse(&buf[..n]).unwrap();
        asm.push(&MtData2::parse(frame.payload()).unwrap())
    }

    fn sample(a: Assembled) -> ImuSample {
        match a {
            Assembled::New(s) | Assembled::SameInstant(s) => s,
        }
    }

    #[test]
    fn counter_and_time_wrap() {
        let mut asm = SampleAssembler::new();
        let s = sample(push(
            &mut asm,
            &[
                Item::PacketCounter(65534),
                Item::SampleTimeFine(u32::MAX - 99),
            ],
        ));
        assert_eq!((s.sample_time_ticks, s.dropped_before), (0, 0));
        let s = sample(push(
            &mut asm,
            &[Item::PacketCounter(65535), Item::SampleTimeFine(0)],
        ));
        assert_eq!((s.sample_time_ticks, s.dropped_before), (100, 0));
        // Counter wraps 65535 → 2: 0 and 1 were lost.
        let s = sample(push(
            &mut asm,
            &[Item::PacketCounter(2), Item::SampleTimeFine(300)],
        ));
        assert_eq!((s.sample_time_ticks, s.dropped_before), (400, 2));
        assert!((s.sensor_time_s - 0.04).abs() < 1e-12);
        assert_eq!(asm.dropped, 2);
    }

    #[test]
    fn items_of_one_instant_merge_and_others_are_held() {
        let mut asm = SampleAssembler::new();
        let acc = Item::Acceleration(Floats::f32_enu([0.0, 0.0, 9.81]));
        let q = Item::Quaternion(Floats::f32_enu([1.0, 0.0, 0.0, 0.0]));
        assert!(matches!(
            push(&mut asm, &[Item::SampleTimeFine(10), acc]),
            Assembled::New(_)
        ));
        let s = push(&mut asm, &[Item::SampleTimeFine(10), q]);
        let Assembled::SameInstant(s) = s else {
            panic!("{s:?}")
        };
        assert!(s.fresh.contains(Fresh::ORIENTATION) && s.fresh.contains(Fresh::ACCELERATION));
        let s = sample(push(&mut asm, &[Item::SampleTimeFine(35)]));
        assert!(!s.fresh.contains(Fresh::ACCELERATION));
        assert!((s.acceleration_m_s2[2] - 9.81).abs() < 1e-5, "held value");
        assert_eq!(s.sample_time_ticks, 25);
    }

    proptest::proptest! {
        /// Any well-formed MTData2 payload (random XDIs and sizes, known items with wrong sizes) is
        /// taken without panicking, and sensor time never goes backwards.
        #[test]
        fn random_payloads_never_panic(
            items in proptest::collection::vec(
                (proptest::prelude::any::<u16>(), proptest::collection::vec(proptest::prelude::any::<u8>(), 0..20)),
                0..12,
            ),
            known in proptest::collection::vec((0usize..6, proptest::prelude::any::<u64>()), 0..12),
        ) {
            let mut asm = SampleAssembler::new();
            let mut last_ticks = 0;
            let known_xdis = [0x1020u16, 0x1060, 0x2010, 0x4020, 0x8020, 0xE020];
            for (i, (xdi, data)) in items.iter().enumerate() {
                // Mix random items with known XDIs carrying arbitrary (often wrong-sized) data.
                let xdi = known.get(i).map_or(*xdi, |(k, _)| known_xdis[*k]);
                let mut payload = Vec::new();
                payload.extend_from_slice(&xdi.to_be_bytes());
                payload.push(data.len() as u8);
                payload.extend_from_slice(data);
                if let Some((_, bits)) = known.get(i) {
                    payload.extend_from_slice(&[0x10, 0x60, 4]);
                    payload.extend_from_slice(&(*bits as u32).to_be_bytes());
                }
                let Ok(d) = MtData2::parse(&payload) else { continue };
                let s = sample(asm.push(&d));
                proptest::prop_assert!(s.sample_time_ticks >= last_ticks);
                last_ticks = s.sample_time_ticks;
            }
        }
    }

    #[test]
    fn euler_round_trip() {
        let q = quat_from_euler(0.1, -0.2, 0.3);
        let e = euler_rad(q);
        for (a, b) in e.iter().zip([0.1, -0.2, 0.3]) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}
