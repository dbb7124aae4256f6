//! `dyret decode` as a user runs it: the built binary, stdin in, JSON lines out.

use std::io::Write;
use std::process::{Command, Stdio};

fn run(args: &[&str], stdin: &[u8]) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .arg("decode")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(stdin).unwrap();
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

#[test]
fn hex_capture_becomes_json_lines() {
    let capture = "0xFF 0xFF 0xFD 0x00 0x01 0x03 0x00 0x01 0x19 0x4E\n\
                   FF FF FD 00 01 07 00 55 00 06 04 26 65 5D\n\
                   12 34\n";
    let (code, stdout, stderr) = run(&["--protocol", "dynamixel"], capture.as_bytes());
    assert_eq!(code, 0, "{stderr}");
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[0]["instruction"], "ping");
    assert_eq!(lines[1]["kind"], "status");
    assert_eq!(lines[1]["data"], serde_json::json!([6, 4, 0x26]));
    assert_eq!(lines[2]["reason"], "garbage");
    // Stable field order, for jq and for eyes.
    assert!(stdout
        .lines()
        .next()
        .unwrap()
        .starts_with(r#"{"kind":"instruction","offset":0,"id":1,"#));
}

#[test]
fn raw_bytes_with_the_flag() {
    let wire = [
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x06, 0x00, 0x03, 0x40, 0x00, 0x01, 0xDB, 0x66,
    ];
    let (code, stdout, _) = run(&["--protocol", "dynamixel", "--raw"], &wire);
    assert_eq!(code, 0);
    assert_eq!(
        stdout,
        "{\"kind\":\"instruction\",\"offset\":0,\"id\":1,\"instruction\":\"write\",\"address\":64,\"length\":1,\"data\":[1]}\n"
    );
}

#[test]
fn bad_hex_digit_is_a_clear_error() {
    let (code, stdout, stderr) = run(&["--protocol", "dynamixel"], b"FF FF\nFD 0Z");
    assert_ne!(code, 0);
    assert!(stdout.is_empty());
    assert!(
        stderr.contains("bad hex digit 'Z' at line 2, column 5"),
        "{stderr}"
    );
}

#[test]
fn xbus_reference_vector_b_decodes_from_the_command_line() {
    let (code, stdout, stderr) = run(
        &["--protocol", "xbus"],
        b"FA FF 36 26 10 20 02 46 82 10 60 04 01 C4 FC 3E 20 10 10 3F 71 CE 6C BE A5 6B CF\n\
          3C 61 3B D8 BD 69 1D 25 E0 20 04 00 40 00 03 12",
    );
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["message"], "mtdata2");
    let items = v["items"].as_array().unwrap();
    assert_eq!(items[0]["item"], "packet_counter");
    assert_eq!(items[0]["value"], 18050);
    let q = items[2]["value"].as_array().unwrap();
    assert!((q[0].as_f64().unwrap() - 0.944556).abs() < 1e-6);
}
