//! The emulated MTi-30 on its own, byte for byte.

use std::time::Duration;

use dyret_firmware_protocol::xbus::{
    encode_frame, BaudRate, CoordinateFrame, DataType, ErrorCode, Event, Item, Message,
    OutputConfiguration, OutputRate, OutputSetting, Precision, ResetOrientationCode, StreamDecoder,
};
use dyret_sim::clock::SimTime;
use dyret_sim::devices::mti::{
    applied_rate_hz, apply_output_limits, xdi_with, EmulatedMti, MtiConfig, MtiState,
};
use dyret_sim::plant::ImuReading;
use dyret_sim::wire::Line;
use proptest::prelude::*;

const BAUD: u32 = 115_200;

struct Bench {
    dev: EmulatedMti,
    now: SimTime,
    out: Line,
    reading: ImuReading,
    decoder: StreamDecoder,
}

impl Bench {
    fn new(cfg: MtiConfig) -> Self {
        Self {
            dev: EmulatedMti::new(cfg, SimTime::ZERO),
            now: SimTime::ZERO,
            out: Line::new(),
            reading: ImuReading::default(),
            decoder: StreamDecoder::new(),
        }
    }

    /// Advance to `now + d`, polling every 1 ms; returns the frames (raw bytes) received meanwhile.
    fn run(&mut self, d: Duration) -> Vec<Vec<u8>> {
        let end = self.now.after(d);
        let mut frames = Vec::new();
        while self.now < end {
            self.now = self.now.after(Duration::from_millis(1)).min(end);
            self.dev.poll(self.now, &self.reading, &mut self.out, BAUD);
            let mut buf = [0u8; 4096];
            let n = self.out.receive(self.now, &mut buf);
            self.decoder.decode(&buf[..n], &mut |ev| {
                if let Event::Frame { frame, .. } = ev {
                    frames.push(frame.bytes().to_vec());
                }
            });
        }
        frames
    }

    fn send(&mut self, msg: &Message<'_>) {
        let mut buf = [0u8; 300];
        let n = msg.encode(&mut buf).unwrap();
        self.dev.on_bytes(self.now, &buf[..n], BAUD);
    }

    /// Send `msg` and return the frames of the next 20 ms.
    fn ask(&mut self, msg: &Message<'_>) -> Vec<Vec<u8>> {
        self.send(msg);
        self.run(Duration::from_millis(20))
    }

    fn enter_config(&mut self) {
        let frames = self.run(Duration::from_millis(150));
        assert_eq!(frames, vec![vec![0xFA, 0xFF, 0x3E, 0x00, 0xC3]], "WakeUp");
        self.send(&Message::WakeUpAck);
        assert_eq!(self.dev.state(), MtiState::Config);
    }
}

fn decode(frame: &[u8]) -> Message<'_> {
    let f = dyret_firmware_protocol::xbus::Frame::parse(frame).unwrap();
    // The frame borrows `frame`, so the message does too.
    Message::from_parts(
        dyret_firmware_protocol::xbus::MessageId(f.mid()),
        f.payload(),
    )
    .unwrap()
}

#[test]
fn wakes_up_then_measures_without_ack() {
    let mut b = Bench::new(MtiConfig::default());
    let frames = b.run(Duration::from_millis(99));
    assert!(frames.is_empty(), "silent while booting");
    let frames = b.run(Duration::from_millis(2));
    assert_eq!(frames, vec![vec![0xFA, 0xFF, 0x3E, 0x00, 0xC3]]);
    assert!(matches!(b.dev.state(), MtiState::AwaitingWakeUpAck { .. }));
    b.run(Duration::from_millis(500));
    assert_eq!(b.dev.state(), MtiState::Measurement);
    let frames = b.run(Duration::from_secs(1));
    assert!((99..=101).contains(&frames.len()), "{}", frames.len());
    for f in &frames {
        assert_eq!(f.len(), 73, "the reference's 73-byte frame");
        let Message::MtData2(d) = decode(f) else {
            panic!()
        };
        let items: Vec<Item<'_>> = d.items().map(Result::unwrap).collect();
        assert_eq!(items.len(), 6);
        let Item::Acceleration(a) = items[3] else {
            panic!("{items:?}")
        };
        assert!((a.values[2] - 9.80665).abs() < 1e-5);
    }
}

#[test]
fn wake_up_ack_keeps_config_and_identity_replies_are_exact() {
    let mut b = Bench::new(MtiConfig::default());
    b.enter_config();
    assert!(
        b.run(Duration::from_secs(1)).is_empty(),
        "no data in Config"
    );
    let did = b.ask(&Message::ReqDid);
    let cs = 0u8.wrapping_sub(
        [0xFFu8, 0x01, 0x04, 0x03, 0x70, 0x00, 0x01]
            .iter()
            .fold(0u8, |a, &x| a.wrapping_add(x)),
    );
    assert_eq!(
        did,
        vec![vec![0xFA, 0xFF, 0x01, 0x04, 0x03, 0x70, 0x00, 0x01, cs]]
    );
    let pc = b.ask(&Message::ReqProductCode);
    let Message::ProductCode(code) = decode(&pc[0]) else {
        panic!()
    };
    assert_eq!(code.as_str(), "MTi-30-2A8G4");
    let fw = b.ask(&Message::ReqFwRev);
    assert!(matches!(decode(&fw[0]), Message::FirmwareRev(r) if (r.major, r.minor) == (1, 8)));
    assert_eq!(
        b.ask(&Message::GoToConfig),
        vec![vec![0xFA, 0xFF, 0x31, 0x00, 0xD0]]
    );
    assert_eq!(
        b.ask(&Message::GoToMeasurement)[0],
        vec![0xFA, 0xFF, 0x11, 0x00, 0xF0]
    );
    assert_eq!(b.dev.state(), MtiState::Measurement);
}

#[test]
fn configuration_messages_in_measurement_get_invalid_message() {
    let mut b = Bench::new(MtiConfig::default());
    b.run(Duration::from_millis(700));
    assert_eq!(b.dev.state(), MtiState::Measurement);
    let frames = b.ask(&Message::SetOutputConfiguration(OutputConfiguration::new()));
    assert!(
        frames.contains(&vec![0xFA, 0xFF, 0x42, 0x01, 0x04, 0xBA]),
        "{frames:?}"
    );
    // Identity requests are answered while measuring, and it keeps streaming.
    let frames = b.ask(&Message::ReqDid);
    assert!(frames.iter().any(|f| f[2] == 0x01));
    assert!(frames.iter().any(|f| f[2] == 0x36));
    // Garbage payload for a known MID is invalid too, in Config state.
    b.send(&Message::GoToConfig);
    b.run(Duration::from_millis(20));
    let mut buf = [0u8; 16];
    let n = encode_frame(0x48, &[1, 2, 3], &mut buf).unwrap();
    b.dev.on_bytes(b.now, &buf[..n], BAUD);
    assert_eq!(
        b.run(Duration::from_millis(5)),
        vec![vec![0xFA, 0xFF, 0x42, 0x01, 0x04, 0xBA]]
    );
}

#[test]
fn goto_config_is_acked_while_streaming_and_can_be_ignored() {
    let mut b = Bench::new(MtiConfig::default());
    b.run(Duration::from_millis(700));
    b.dev.ignore_next_goto_config(2);
    for _ in 0..2 {
        let frames = b.ask(&Message::GoToConfig);
        assert!(
            frames.iter().all(|f| f[2] == 0x36),
            "ignored, still streaming"
        );
        assert_eq!(b.dev.state(), MtiState::Measurement);
    }
    let frames = b.ask(&Message::GoToConfig);
    assert!(frames.contains(&vec![0xFA, 0xFF, 0x31, 0x00, 0xD0]));
    assert_eq!(b.dev.state(), MtiState::Config);
    assert_eq!(b.dev.stats().goto_config_ignored, 2);
}

#[test]
fn output_configuration_limits() {
    assert_eq!(applied_rate_hz(100, 400), 100);
    assert_eq!(applied_rate_hz(1000, 400), 400);
    assert_eq!(applied_rate_hz(150, 400), 100);
    assert_eq!(applied_rate_hz(300, 400), 200);
    assert_eq!(applied_rate_hz(3000, 2000), 2000);
    assert_eq!(applied_rate_hz(150, 2000), 125);
    assert_eq!(applied_rate_hz(1, 2000), 1);
    let req = OutputConfiguration::from_settings(&[
        OutputSetting::new(0x1020, 0xFFFF),
        OutputSetting::new(0x2010, 1000),
        OutputSetting::new(0x4020, 1000),
        OutputSetting::new(0x5042, 100), // LatLon: no GNSS on an MTi-30
        OutputSetting::new(0x8020, 0),
        OutputSetting::new(0xC020, 400),
    ])
    .unwrap();
    let applied = apply_output_limits(&req);
    let got: Vec<(u16, OutputRate)> = applied
        .settings()
        .iter()
        .map(|s| (s.xdi.0, s.rate))
        .collect();
    assert_eq!(
        got,
        vec![
            (0x1020, OutputRate::EveryPacket),
            (0x2010, OutputRate::Hz(400)),
            (0x4020, OutputRate::Hz(1000)),
            (0xC020, OutputRate::Hz(100)),
        ]
    );
    // The ack echoes exactly that.
    let mut b = Bench::new(MtiConfig::default());
    b.enter_config();
    let frames = b.ask(&Message::SetOutputConfiguration(req));
    assert_eq!(frames.len(), 1);
    assert!(matches!(decode(&frames[0]), Message::OutputConfiguration(c) if c == applied));
}

#[test]
fn baud_rate_takes_effect_at_reset() {
    let mut b = Bench::new(MtiConfig::default());
    b.enter_config();
    let frames = b.ask(&Message::SetBaudrate(BaudRate::Unknown(0x77)));
    assert_eq!(frames, vec![vec![0xFA, 0xFF, 0x42, 0x01, 0x20, 0x9E]]);
    assert_eq!(b.ask(&Message::SetBaudrate(BaudRate::B921600)).len(), 1);
    assert_eq!(b.dev.baud_rate(), 115_200, "not yet");
    let frames = b.ask(&Message::ReqBaudrate);
    assert!(matches!(
        decode(&frames[0]),
        Message::Baudrate(BaudRate::B921600)
    ));
    assert_eq!(
        b.ask(&Message::Reset),
        vec![vec![0xFA, 0xFF, 0x41, 0x00, 0xC0]]
    );
    assert_eq!(b.dev.baud_rate(), 921_600);
    // At 115200 the host now hears noise, not a WakeUp.
    let frames = b.run(Duration::from_millis(200));
    assert!(frames.is_empty(), "{frames:?}");
}

#[test]
fn ned_fp1632_and_heading_reset() {
    let mut out = OutputConfiguration::new();
    out.push(OutputSetting::new(
        xdi_with(
            DataType::Acceleration,
            Precision::Fp1632,
            CoordinateFrame::Ned,
        )
        .0,
        100,
    ))
    .unwrap();
    out.push(OutputSetting::new(
        xdi_with(DataType::EulerAngles, Precision::F64, CoordinateFrame::Enu).0,
        100,
    ))
    .unwrap();
    let mut b = Bench::new(MtiConfig {
        output: out,
        ..MtiConfig::default()
    });
    let yaw = 0.5f64;
    b.reading.orientation = [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()];
    let last_items = |frames: &[Vec<u8>]| {
        let f = frames.iter().rev().find(|f| f[2] == 0x36).unwrap().clone();
        let Message::MtData2(d) = decode(&f) else {
            panic!()
        };
        let items: Vec<Item<'_>> = d.items().map(Result::unwrap).collect();
        let (Item::Acceleration(a), Item::EulerAngles(e)) = (items[0], items[1]) else {
            panic!("{items:?}")
        };
        (a, e)
    };
    let frames = b.run(Duration::from_millis(700));
    let (a, e) = last_items(&frames);
    assert_eq!(
        (a.precision, a.frame),
        (Precision::Fp1632, CoordinateFrame::Ned)
    );
    assert!((a.values[2] + 9.80665).abs() < 1e-9, "{a:?}");
    assert!((e.values[2] - yaw.to_degrees()).abs() < 1e-9, "{e:?}");
    let frames = b.ask(&Message::ResetOrientation(ResetOrientationCode::Heading));
    assert!(frames.contains(&vec![0xFA, 0xFF, 0xA5, 0x00, 0x5C]));
    let (_, e) = last_items(&b.run(Duration::from_millis(50)));
    assert!(e.values[2].abs() < 1e-9, "heading reset: {e:?}");
}

#[test]
fn overflow_sends_error_0x29() {
    let cfg = MtiConfig {
        output: OutputConfiguration::from_settings(&[
            OutputSetting::new(0x1020, 0xFFFF),
            OutputSetting::new(0x4020, 2000),
            OutputSetting::new(0x8020, 2000),
        ])
        .unwrap(),
        ..MtiConfig::default()
    };
    let mut b = Bench::new(cfg);
    let frames = b.run(Duration::from_secs(1));
    let errors = frames
        .iter()
        .filter(|f| {
            matches!(
                decode(f),
                Message::Error {
                    code: ErrorCode::DataOverflow,
                    ..
                }
            )
        })
        .count();
    assert!(errors >= 1);
    assert!(b.dev.stats().mtdata2_overflowed > 0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Random bytes (with valid frames of every known MID mixed in) at random times never panic the
    /// device, in any state.
    #[test]
    fn random_bytes_never_panic(
        chunks in proptest::collection::vec(
            (proptest::collection::vec(any::<u8>(), 0..64), 0u64..30_000_000, any::<u8>(), any::<bool>()),
            0..40,
        ),
        start_measuring in any::<bool>(),
    ) {
        let mut b = Bench::new(MtiConfig::default());
        if start_measuring {
            b.run(Duration::from_millis(700));
        } else {
            b.enter_config();
        }
        for (bytes, dt_ns, mid, framed) in chunks {
            if framed {
                // A checksum-valid frame with an arbitrary MID and payload.
                let mut buf = [0u8; 80];
                let n = encode_frame(mid, &bytes, &mut buf).unwrap();
                b.dev.on_bytes(b.now, &buf[..n], BAUD);
            } else {
                b.dev.on_bytes(b.now, &bytes, BAUD);
            }
            b.run(Duration::from_nanos(dt_ns));
        }
    }
}
