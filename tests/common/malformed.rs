//! The malformed control-socket requests of the robustness tests (`tests/socket_api.rs` against
//! a fake service, `tests/daemon_process.rs` against the real daemon): one generator, so both
//! tests throw the same kinds of garbage.

use dyret::daemon::api::{ErrorKind, MAX_REQUEST_BYTES};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// One malformed request and the error it must get.
pub fn malformed_case(rng: &mut ChaCha8Rng, n: u64) -> (Vec<u8>, ErrorKind, Option<u64>) {
    let valid = [
        format!("{{\"id\":{n},\"cmd\":\"status\"}}"),
        format!("{{\"id\":{n},\"cmd\":\"walk\",\"complexity\":0.5,\"duration_s\":3.0}}"),
        format!("{{\"id\":{n},\"cmd\":\"torque\",\"on\":true}}"),
    ];
    match rng.random_range(0..9u32) {
        0 => {
            // Random bytes with at least one byte that is never UTF-8.
            let len = rng.random_range(1..200usize);
            let mut bytes: Vec<u8> = (0..len)
                .map(|_| rng.random::<u8>())
                .map(|b| if b == b'\n' { b'x' } else { b })
                .collect();
            let at = rng.random_range(0..bytes.len());
            bytes[at] = 0xff;
            (bytes, ErrorKind::Malformed, None)
        }
        1 => {
            let text = &valid[rng.random_range(0..valid.len())];
            let cut = rng.random_range(0..text.len());
            (text.as_bytes()[..cut].to_vec(), ErrorKind::Malformed, None)
        }
        2 => {
            let texts = [
                "[1,2,3]",
                "[]",
                "42",
                "-1.5e3",
                "\"status\"",
                "null",
                "true",
                "[{\"cmd\":\"status\"}]",
            ];
            (
                texts[rng.random_range(0..texts.len())].as_bytes().to_vec(),
                ErrorKind::Malformed,
                None,
            )
        }
        3 => {
            let len = rng.random_range(1..20usize);
            let name: String = (0..len)
                .map(|_| char::from(b'a' + rng.random_range(0..26u8)))
                .collect();
            let name = if dyret::daemon::socket::KNOWN_COMMANDS.contains(&name.as_str()) {
                format!("{name}_not")
            } else {
                name
            };
            let text = match rng.random_range(0..4u32) {
                0 => format!("{{\"id\":{n},\"cmd\":\"{name}\"}}"),
                1 => format!("{{\"id\":{n}}}"),
                2 => format!("{{\"id\":{n},\"cmd\":{}}}", rng.random::<u16>()),
                _ => format!("{{\"id\":{n},\"command\":\"status\"}}"),
            };
            (text.into_bytes(), ErrorKind::UnknownCommand, Some(n))
        }
        4 => {
            let texts = [
                format!("{{\"id\":{n},\"cmd\":\"torque\"}}"),
                format!("{{\"id\":{n},\"cmd\":\"torque\",\"on\":\"yes\"}}"),
                format!("{{\"id\":{n},\"cmd\":\"walk\",\"complexity\":\"x\",\"duration_s\":1}}"),
                format!("{{\"id\":{n},\"cmd\":\"walk\",\"duration_s\":1}}"),
                format!("{{\"id\":{n},\"cmd\":\"walk\",\"complexity\":0.5,\"genotype\":\"abc\",\"duration_s\":1}}"),
                format!("{{\"id\":{n},\"cmd\":\"operator\",\"action\":\"dance\"}}"),
                format!("{{\"id\":{n},\"cmd\":\"operator\",\"action\":\"continue\",\"distance_m\":\"far\"}}"),
                // (`experiment`'s own `id` shares its key with the envelope's: a number fails.)
                format!("{{\"id\":{n},\"cmd\":\"experiment\"}}"),
                format!("{{\"id\":{n},\"cmd\":\"experiment_start\",\"config\":[]}}"),
            ];
            (
                texts[rng.random_range(0..texts.len())].clone().into_bytes(),
                ErrorKind::InvalidArgument,
                Some(n),
            )
        }
        5 => {
            let len = MAX_REQUEST_BYTES + rng.random_range(1..100_000usize);
            let mut bytes = format!("{{\"id\":{n},\"cmd\":\"status\",\"pad\":\"").into_bytes();
            bytes.resize(len, b'a');
            (bytes, ErrorKind::Oversized, None)
        }
        6 => {
            let spaces = rng.random_range(0..4usize);
            (vec![b' '; spaces], ErrorKind::Malformed, None)
        }
        7 => {
            let texts: [&[u8]; 4] = [
                b"\0",
                b"\0\0\0{\"cmd\":\"status\"}",
                b"{\"cmd\":\"status\0\"}",
                b"{\"id\":1,\0\"cmd\":\"status\"}",
            ];
            (
                texts[rng.random_range(0..texts.len())].to_vec(),
                ErrorKind::Malformed,
                None,
            )
        }
        _ => {
            // Valid UTF-8 that is not JSON.
            let texts = [
                "status",
                "{cmd: status}",
                "{'cmd':'status'}",
                "{\"cmd\":\"status\",}",
            ];
            (
                texts[rng.random_range(0..texts.len())].as_bytes().to_vec(),
                ErrorKind::Malformed,
                None,
            )
        }
    }
}
