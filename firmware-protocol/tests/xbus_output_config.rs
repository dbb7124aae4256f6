//! Output configuration bandwidth: the reference's 73-byte frame budget and a brute-force simulation.

use dyret_firmware_protocol::xbus::output_config::{distinct_instants_per_s, line_bytes_per_s};
use dyret_firmware_protocol::xbus::*;
use proptest::prelude::*;

/// PacketCounter + SampleTimeFine + Quaternion + Acceleration + RateOfTurn + StatusWord at one rate.
fn seventy_three_byte_config(rate_hz: u16) -> OutputConfiguration {
    let xdis = [0x1020, 0x1060, 0x2010, 0x4020, 0x8020, 0xE020];
    let settings: Vec<OutputSetting> = xdis
        .iter()
        .map(|&x| OutputSetting::new(x, rate_hz))
        .collect();
    OutputConfiguration::from_settings(&settings).unwrap()
}

#[test]
fn the_reference_frame_is_73_bytes() {
    let bw = seventy_three_byte_config(100).bandwidth().unwrap();
    assert_eq!(bw.messages_per_s, 100);
    assert_eq!(bw.bytes_per_s, 7300);
}

#[test]
fn max_rates_match_the_reference_budget() {
    // ~158 Hz at 115200, ~631 Hz at 460800, ~1262 Hz at 921600 (8N1: 10 bits per byte).
    for (baud, max_hz) in [(115_200, 157), (460_800, 631), (921_600, 1262)] {
        assert!(
            seventy_three_byte_config(max_hz).fits(baud).unwrap(),
            "{baud} {max_hz}"
        );
        assert!(
            !seventy_three_byte_config(max_hz + 1).fits(baud).unwrap(),
            "{baud} {max_hz}"
        );
    }
    assert_eq!(line_bytes_per_s(115_200), 11_520);
}

#[test]
fn vector_c_configuration_bandwidth() {
    let cfg = OutputConfiguration::from_settings(&[
        OutputSetting::new(0x1020, 0xFFFF),
        OutputSetting::new(0x1060, 0xFFFF),
        OutputSetting::new(0x2010, 100),
        OutputSetting::new(0x4020, 400),
        OutputSetting::new(0x8020, 400),
        OutputSetting::new(0xC020, 100),
        OutputSetting::new(0xE020, 0xFFFF),
        OutputSetting::new(0x5042, 100),
        OutputSetting::new(0x5022, 100),
        OutputSetting::new(0xD012, 100),
    ])
    .unwrap();
    let bw = cfg.bandwidth().unwrap();
    // Instants: the 400 Hz grid contains the 100 Hz one.
    assert_eq!(bw.messages_per_s, 400);
    // 100·(19+15+15+9+21) + 400·(15+15) + 400·(5+7+7 every packet + 5 overhead)
    assert_eq!(bw.bytes_per_s, 100 * 79 + 400 * 30 + 400 * 24);
    assert!(!cfg.fits(115_200).unwrap());
    assert!(cfg.fits(460_800).unwrap());
}

#[test]
fn unknown_sizes_and_no_rate_are_errors() {
    let unknown = OutputConfiguration::from_settings(&[OutputSetting::new(0x7777, 10)]).unwrap();
    assert_eq!(
        unknown.bandwidth(),
        Err(BandwidthError::UnknownItemSize(Xdi(0x7777)))
    );
    let every = OutputConfiguration::from_settings(&[OutputSetting::new(0x1020, 0xFFFF)]).unwrap();
    assert_eq!(every.bandwidth(), Err(BandwidthError::NoPeriodicOutput));
    let mut full = OutputConfiguration::new();
    for _ in 0..32 {
        full.push(OutputSetting::new(0x1020, 1)).unwrap();
    }
    assert_eq!(
        full.push(OutputSetting::new(0x1020, 1)),
        Err(OutputConfigError::TooManySettings)
    );
}

/// Divisors of 7200, so every rate set has its instants on a 7200 Hz grid.
fn rate() -> impl Strategy<Value = u16> {
    let divisors: Vec<u16> = (1..=7200u16).filter(|d| 7200 % d == 0).collect();
    proptest::sample::select(divisors)
}

/// Simulates one second on the 7200 Hz grid: one message per instant with every item due.
fn brute_force(settings: &[(u16, u16, bool)]) -> (u64, u64) {
    let (mut msgs, mut bytes) = (0u64, 0u64);
    for tick in 0..7200u32 {
        let due: Vec<_> = settings
            .iter()
            .filter(|(_, r, every)| !every && tick % (7200 / u32::from(*r)) == 0)
            .collect();
        if due.is_empty() {
            continue;
        }
        msgs += 1;
        let every: u64 = settings
            .iter()
            .filter(|s| s.2)
            .map(|s| u64::from(s.0))
            .sum();
        bytes += 5 + every + due.iter().map(|s| u64::from(s.0)).sum::<u64>();
    }
    (msgs, bytes)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0004), ..ProptestConfig::default() })]

    #[test]
    fn bandwidth_matches_a_simulated_second(
        picks in proptest::collection::vec((proptest::sample::select(vec![0x1020u16, 0x1060, 0x2010, 0x4020, 0x8020, 0xE020, 0x0810]), rate(), proptest::bool::weighted(0.2)), 1..8)
    ) {
        prop_assume!(picks.iter().any(|p| !p.2));
        let settings: Vec<OutputSetting> = picks
            .iter()
            .map(|&(x, r, every)| OutputSetting::new(x, if every { 0xFFFF } else { r }))
            .collect();
        let cfg = OutputConfiguration::from_settings(&settings).unwrap();
        let sized: Vec<(u16, u16, bool)> = picks
            .iter()
            .map(|&(x, r, every)| {
                let len = Xdi(x).data_type().unwrap().data_len(Precision::F32) as u16 + 3;
                (len, r, every)
            })
            .collect();
        let (msgs, bytes) = brute_force(&sized);
        let bw = cfg.bandwidth().unwrap();
        prop_assert_eq!(bw.messages_per_s, msgs);
        prop_assert_eq!(bw.bytes_per_s, bytes);
    }

    #[test]
    fn distinct_instants_match_brute_force(rates in proptest::collection::btree_set(rate(), 1..10)) {
        let rates: Vec<u16> = rates.into_iter().collect();
        let brute = (0..7200u32)
            .filter(|t| rates.iter().any(|&r| t % (7200 / u32::from(r)) == 0))
            .count() as u64;
        prop_assert_eq!(distinct_instants_per_s(&rates), brute);
    }
}
