//! `dyret console` against bad input, through real sockets on loopback: 1,000 malformed HTTP
//! requests (each answered 4xx), 1,000 bad WebSocket messages (each closed with 1002, 1007 or
//! 1008), none of which reaches the daemon (its own request counters say so); two clients
//! answering one prompt (the first wins, the other is told, the next prompt is untouched); and a
//! console on a non-loopback address refusing a request without its token (401) before it
//! reaches anything.

#[path = "common/console_stack.rs"]
mod console_stack;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use console_stack::Stack;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Sends `raw` on a new connection and returns the answer's status code (none: the connection
/// closed without one).
fn http_status(addr: SocketAddr, raw: &[u8]) -> Option<u16> {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10))).ok();
    // The server may answer and close before it reads everything (a refused body).
    let _ = s.write_all(raw);
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    while !buf.windows(2).any(|w| w == b"\r\n") {
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => break,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
        }
    }
    let text = String::from_utf8_lossy(&buf);
    text.strip_prefix("HTTP/1.1 ")
        .and_then(|rest| rest.get(..3))
        .and_then(|code| code.parse().ok())
}

fn post(addr: SocketAddr, path: &str, content_type: &str, body: &[u8], extra: &str) -> Vec<u8> {
    let mut r = format!(
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n{extra}\r\n",
        body.len()
    )
    .into_bytes();
    r.extend_from_slice(body);
    r
}

fn get(addr: SocketAddr, path: &str, extra: &str) -> Vec<u8> {
    format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n{extra}\r\n").into_bytes()
}

/// Malformed request number `i`: a mix of broken HTTP, refused origins and hosts, and bodies
/// the console's API does not take.
fn malformed_request(addr: SocketAddr, i: usize, rng: &mut ChaCha8Rng) -> Vec<u8> {
    let json = "application/json";
    let junk: String = (0..rng.random_range(1..40))
        .map(|_| char::from(rng.random_range(b'!'..=b'~')))
        .collect();
    match i % 24 {
        0 => format!("{junk}\r\n\r\n").into_bytes(),
        1 => b"GET /\r\n\r\n".to_vec(),
        2 => format!("GET / HTTP/1.1\r\nHost: {addr}\r\nno colon here\r\n\r\n").into_bytes(),
        3 => post(addr, "/api/operator", json, junk.as_bytes(), ""),
        4 => post(addr, "/api/operator", json, br#"{"action":"continue"}"#, ""),
        5 => post(addr, "/api/operator", json, br#"{"action":"dance","prompt":1}"#, ""),
        6 => post(addr, "/api/operator", "text/plain", br#"{"action":"continue","prompt":1}"#, ""),
        7 => post(addr, "/api/operator", json, br#"{"action":"continue","prompt":-1}"#, ""),
        8 => post(addr, "/api/operator", json, br#"{"action":"continue","prompt":1,"extra":true}"#, ""),
        9 => post(addr, "/api/command", json, br#"{"cmd":"dance"}"#, ""),
        10 => post(addr, "/api/command", json, br#"["rest"]"#, ""),
        11 => post(addr, "/api/experiment", json, br#"{"complexity":"high","evaluations":8}"#, ""),
        12 => post(addr, "/api/experiment", json, &vec![b' '; 20_000], ""),
        13 => get(addr, "/api/experiments/..%2F..%2Fetc/history", ""),
        14 => get(addr, "/api/experiments/x/replay/first", ""),
        15 => format!("DELETE /api/estop HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").into_bytes(),
        16 => get(addr, &format!("/no-such-page/{}", junk.replace(['?', '#', '%'], "_")), ""),
        17 => post(addr, "/api/estop", json, junk.as_bytes(), ""),
        18 => get(addr, "/ws", ""),
        19 => post(addr, "/api/estop", json, b"{}", "Origin: http://evil.example\r\n"),
        20 => format!(
            "POST /api/command HTTP/1.1\r\nHost: evil.example\r\nContent-Type: {json}\r\n\
             Content-Length: 14\r\nConnection: close\r\n\r\n{{\"cmd\":\"rest\"}}"
        )
        .into_bytes(),
        21 => format!("GET / HTTP/1.1\r\nHost: {addr}\r\nX-Big: {}\r\n\r\n", "a".repeat(600_000)).into_bytes(),
        22 => post(addr, "/api/operator", json, br#"{"action":"continue","prompt":1,"distance_m":"NaN"}"#, ""),
        _ => format!("POST /api/command HTTP/1.1\r\nHost: {addr}\r\nContent-Type: {json}\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\nzz\r\n{junk}\r\n0\r\n\r\n").into_bytes(),
    }
}

#[test]
fn a_thousand_malformed_http_requests_are_refused_and_none_reaches_the_daemon() {
    let stack = Stack::start("max");
    let addr = stack.addr;
    let before = stack.requests_but_status();
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let mut by_code = std::collections::BTreeMap::<u16, usize>::new();
    for i in 0..1000 {
        let raw = malformed_request(addr, i, &mut rng);
        let code = http_status(addr, &raw);
        match code {
            Some(c) if (400..500).contains(&c) => *by_code.entry(c).or_default() += 1,
            other => panic!(
                "request {i} ({:?}…) answered {other:?}, not 4xx",
                String::from_utf8_lossy(&raw[..raw.len().min(120)])
            ),
        }
    }
    eprintln!("1,000 malformed requests answered: {by_code:?}");
    assert!(by_code.len() >= 6, "{by_code:?}");
    assert_eq!(
        stack.requests_but_status(),
        before,
        "a malformed request reached the daemon"
    );
    // The console still works.
    assert_eq!(http_status(addr, &get(addr, "/api/status", "")), Some(200));
}

/// One WebSocket frame from a client: `fin`, `rsv1`, opcode, masked or not.
fn frame(opcode: u8, payload: &[u8], masked: bool, rsv1: bool) -> Vec<u8> {
    let mut f = vec![0x80 | if rsv1 { 0x40 } else { 0 } | opcode];
    let mask_bit = if masked { 0x80 } else { 0 };
    match payload.len() {
        n if n < 126 => f.push(mask_bit | n as u8),
        n if n < 65_536 => {
            f.push(mask_bit | 126);
            f.extend_from_slice(&(n as u16).to_be_bytes());
        }
        n => {
            f.push(mask_bit | 127);
            f.extend_from_slice(&(n as u64).to_be_bytes());
        }
    }
    if masked {
        let key = [0x37, 0xfa, 0x21, 0x3d];
        f.extend_from_slice(&key);
        f.extend(payload.iter().enumerate().map(|(i, b)| b ^ key[i % 4]));
    } else {
        f.extend_from_slice(payload);
    }
    f
}

/// Opens a WebSocket to `/ws` by hand, sends `bad`, and returns the close code the server
/// sent (none: it closed without a close frame).
fn ws_close_code(addr: SocketAddr, bad: &[u8]) -> Option<u16> {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10))).ok();
    let handshake = format!(
        "GET /ws HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    );
    s.write_all(handshake.as_bytes()).expect("handshake");
    let mut buf = Vec::new();
    let mut chunk = [0u8; 8192];
    let header_end = loop {
        if let Some(p) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break p + 4;
        }
        let n = s.read(&mut chunk).expect("handshake answer");
        assert!(n > 0, "closed during the handshake");
        buf.extend_from_slice(&chunk[..n]);
    };
    assert!(
        buf.starts_with(b"HTTP/1.1 101"),
        "{}",
        String::from_utf8_lossy(&buf)
    );
    let mut rest = buf.split_off(header_end);
    s.write_all(bad).expect("send");
    // Read server frames (welcome, status, …) until the close frame.
    loop {
        while rest.len() >= 2 {
            let opcode = rest[0] & 0x0f;
            let (len, start) = match rest[1] & 0x7f {
                126 if rest.len() >= 4 => (usize::from(u16::from_be_bytes([rest[2], rest[3]])), 4),
                127 if rest.len() >= 10 => (
                    u64::from_be_bytes(rest[2..10].try_into().expect("8 bytes")) as usize,
                    10,
                ),
                126 | 127 => break,
                n => (usize::from(n), 2),
            };
            if rest.len() < start + len {
                break;
            }
            if opcode == 0x8 {
                return (len >= 2).then(|| u16::from_be_bytes([rest[start], rest[start + 1]]));
            }
            rest.drain(..start + len);
        }
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => return None,
            Ok(n) => rest.extend_from_slice(&chunk[..n]),
        }
    }
}

/// Bad WebSocket message number `i` and the close code it must get.
fn bad_ws_message(i: usize, rng: &mut ChaCha8Rng) -> (Vec<u8>, &'static [u16]) {
    let junk: Vec<u8> = (0..rng.random_range(1..30))
        .map(|_| rng.random_range(b'!'..=b'~'))
        .collect();
    match i % 10 {
        0 => (frame(0x1, &[0xff, 0xfe, 0x80, b'{'], true, false), &[1007]),
        1 => (frame(0x1, &junk, true, false), &[1007]),
        2 => (frame(0x1, br#"{"type":"estop"}"#, true, false), &[1008]),
        3 => (frame(0x2, &junk, true, false), &[1008]),
        4 => (frame(0x1, br#"{"type":"ping"}"#, false, false), &[1002]),
        5 => (frame(0x3, &junk, true, false), &[1002]),
        6 => (frame(0x1, br#"{"type":"ping"}"#, true, true), &[1002]),
        7 => (frame(0x0, &junk, true, false), &[1002]),
        8 => (frame(0x1, &vec![b'x'; 5000], true, false), &[1008]),
        _ => (frame(0x1, br#"[{"type":"hello"}]"#, true, false), &[1007]),
    }
}

#[test]
fn a_thousand_bad_websocket_messages_close_with_a_reason_and_none_reaches_the_daemon() {
    let stack = Stack::start("max");
    let addr = stack.addr;
    let before = stack.requests_but_status();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut by_code = std::collections::BTreeMap::<u16, usize>::new();
    for i in 0..1000 {
        let (bad, allowed) = bad_ws_message(i, &mut rng);
        let code = ws_close_code(addr, &bad);
        match code {
            Some(c) if allowed.contains(&c) => *by_code.entry(c).or_default() += 1,
            other => panic!(
                "message {i} (kind {}) closed with {other:?}, wanted {allowed:?}",
                i % 10
            ),
        }
    }
    eprintln!("1,000 bad WebSocket messages closed with: {by_code:?}");
    assert_eq!(
        by_code.keys().copied().collect::<Vec<_>>(),
        [1002, 1007, 1008]
    );
    assert_eq!(
        stack.requests_but_status(),
        before,
        "a WebSocket message reached the daemon"
    );
}

fn answer(addr: SocketAddr, seq: u64, client: &str) -> Option<u16> {
    let body = format!(r#"{{"action":"continue","prompt":{seq}}}"#);
    http_status(
        addr,
        &post(
            addr,
            "/api/operator",
            "application/json",
            body.as_bytes(),
            &format!("X-Dyret-Client: {client}\r\n"),
        ),
    )
}

#[test]
fn two_clients_answering_one_prompt_the_first_wins_and_the_journal_says_who() {
    let stack = Stack::start("max");
    let addr = stack.addr;
    let start = br#"{"complexity":0.0,"evaluations":8,"seed":3,"id":"two-clients"}"#;
    assert_eq!(
        http_status(
            addr,
            &post(addr, "/api/experiment", "application/json", start, "")
        ),
        Some(200)
    );
    let prompt = |after: u64| {
        stack.wait_for("a prompt", Duration::from_secs(120), || {
            stack
                .status()
                .prompt
                .filter(|p| p.seq > after)
                .map(|p| p.seq)
        })
    };
    let first = prompt(0);
    assert_eq!(answer(addr, first, "laptop"), Some(200));
    // The phone's answer to the same prompt arrives late: refused, and it must not answer the
    // next one.
    assert_eq!(answer(addr, first, "phone"), Some(409));
    let second = prompt(first);
    assert_eq!(answer(addr, second, "phone"), Some(200));
    let mut seen = first.max(second);
    for _ in 0..40 {
        let next = stack.wait_for(
            "the next prompt or the end",
            Duration::from_secs(120),
            || {
                let s = stack.status();
                match s.prompt {
                    Some(p) if p.seq > seen => Some(Some(p.seq)),
                    // No prompt and no experiment running: it finished.
                    None if s.experiment.as_ref().is_none_or(|e| e.evaluations == 8) => Some(None),
                    _ => None,
                }
            },
        );
        let Some(seq) = next else { break };
        assert_eq!(answer(addr, seq, "laptop"), Some(200));
        seen = seq;
    }
    let journal = std::fs::read_to_string(stack.state_dir().join("two-clients/journal.jsonl"))
        .expect("journal");
    assert!(
        journal.contains(r#""reset_by":"console laptop from 127.0.0.1""#),
        "{journal}"
    );
    assert!(
        journal.contains(r#""origin":"console phone from 127.0.0.1""#)
            || journal.contains(r#""reset_by":"console phone from 127.0.0.1""#),
        "{journal}"
    );
}

#[test]
fn beyond_loopback_a_request_without_the_token_is_refused_and_reaches_nothing() {
    let mut stack = Stack::start("max");
    let (addr, url) = stack.add_console("0.0.0.0", &[]);
    let token = url
        .split("?token=")
        .nth(1)
        .expect("a generated token in the URL")
        .to_string();
    assert_eq!(token.len(), 32, "{url}");
    let before = stack.requests_but_status();
    let estop = |extra: &str| {
        http_status(
            addr,
            &post(addr, "/api/estop", "application/json", b"{}", extra),
        )
    };
    assert_eq!(estop(""), Some(401));
    assert_eq!(
        estop("Authorization: Bearer 0123456789abcdef0123456789abcdef\r\n"),
        Some(401)
    );
    assert_eq!(http_status(addr, &get(addr, "/api/status", "")), Some(401));
    assert_eq!(
        http_status(addr, &get(addr, "/ws", "Upgrade: websocket\r\n")),
        Some(401)
    );
    // The page itself loads (it reads the token from its URL).
    assert_eq!(http_status(addr, &get(addr, "/", "")), Some(200));
    assert_eq!(
        stack.requests_but_status(),
        before,
        "a refused request reached the daemon"
    );
    assert!(!stack.status().estopped);
    // With the token it works.
    assert_eq!(
        estop(&format!("Authorization: Bearer {token}\r\n")),
        Some(200)
    );
    assert!(stack.status().estopped);
}
