//! Xbus (Xsens MTi) bytes → JSON lines: one object per frame, one per dropped span.
//!
//! Frames: `{"kind":"frame","offset":…,"length":…,"mid":54,"message":"mtdata2", …decoded fields}`;
//! MTData2 items: `{"item":"acceleration","xdi":"0x4020","precision":"f32","frame":"enu","value":[…]}`.
//! Dropped spans: `{"kind":"dropped","offset":…,"length":…,"reason":"bad_checksum"|"garbage"|
//! "too_long"|"truncated","bytes":[…]}`; adjacent drops with the same reason are merged into one span.

use dyret_firmware_protocol::xbus::mtdata2::DataType;
use dyret_firmware_protocol::xbus::{
    stream::DEFAULT_CAPACITY, BaudRate, DropReason, Event, Frame, Item, ItemValue, Message,
    MessageId, MtData2, OutputConfiguration, OutputRate, Precision, StreamDecoder, Xdi,
};
use serde_json::{json, Map, Value};

/// Decodes every frame in `bytes` (end of input included) and emits one JSON object per frame and per
/// dropped span, in stream order.
pub fn decode_all(bytes: &[u8], emit: &mut dyn FnMut(Value)) {
    let mut dec = StreamDecoder::<DEFAULT_CAPACITY>::new();
    let mut pending: Option<PendingDrop> = None;
    let mut on_event = |ev: Event<'_>| match ev {
        Event::Frame { offset, frame } => {
            if let Some(p) = pending.take() {
                emit(p.to_json());
            }
            emit(frame_json(offset, &frame));
        }
        Event::Dropped(d) => match &mut pending {
            Some(p) if p.reason == d.reason && p.offset + p.bytes.len() as u64 == d.offset => {
                p.bytes.extend_from_slice(d.bytes);
            }
            _ => {
                if let Some(p) = pending.replace(PendingDrop {
                    offset: d.offset,
                    reason: d.reason,
                    bytes: d.bytes.to_vec(),
                }) {
                    emit(p.to_json());
                }
            }
        },
    };
    dec.decode(bytes, &mut on_event);
    dec.decode_finish(&mut on_event);
    if let Some(p) = pending.take() {
        emit(p.to_json());
    }
}

/// A dropped span being merged with its neighbours.
struct PendingDrop {
    offset: u64,
    reason: DropReason,
    bytes: Vec<u8>,
}

impl PendingDrop {
    fn to_json(&self) -> Value {
        json!({
            "kind": "dropped",
            "offset": self.offset,
            "length": self.bytes.len(),
            "reason": self.reason.name(),
            "bytes": self.bytes,
        })
    }
}

fn hex16(v: u16) -> String {
    format!("0x{v:04X}")
}

/// The JSON object of one frame.
fn frame_json(offset: u64, frame: &Frame<'_>) -> Value {
    let mut obj = Map::new();
    obj.insert("kind".into(), json!("frame"));
    obj.insert("offset".into(), json!(offset));
    obj.insert("length".into(), json!(frame.bytes().len()));
    obj.insert("mid".into(), json!(frame.mid()));
    match Message::decode(frame) {
        Ok(msg) => {
            obj.insert("message".into(), json!(msg.name()));
            message_fields(&msg, &mut obj);
        }
        Err(e) => {
            let name = MessageId(frame.mid()).name().unwrap_or("unknown");
            obj.insert("message".into(), json!(name));
            obj.insert("error".into(), json!(e.to_string()));
            obj.insert("payload".into(), json!(frame.payload()));
        }
    }
    Value::Object(obj)
}

/// Adds the decoded fields of `msg` to `obj`.
fn message_fields(msg: &Message<'_>, obj: &mut Map<String, Value>) {
    let mut put = |k: &str, v: Value| {
        obj.insert(k.into(), v);
    };
    match msg {
        Message::DeviceId(id) => {
            put("device_id", json!(id));
            put("device_id_hex", json!(format!("{id:08X}")));
        }
        Message::ProductCode(code) => put("product_code", json!(code.as_str())),
        Message::FirmwareRev(r) => {
            put(
                "version",
                json!(format!("{}.{}.{}", r.major, r.minor, r.revision)),
            );
            if let Some((build, scm)) = r.build {
                put("build", json!(build));
                put("scm_revision", json!(scm));
            }
        }
        Message::SetBaudrate(b) | Message::Baudrate(b) => baud_fields(*b, &mut put),
        Message::SetOutputConfiguration(cfg) | Message::OutputConfiguration(cfg) => {
            put("outputs", outputs_json(cfg));
        }
        Message::SetOptionFlags { set, clear } => {
            put("set", json!(set));
            put("clear", json!(clear));
        }
        Message::OptionFlags(flags) => put("flags", json!(flags)),
        Message::ResetOrientation(code) => {
            put("code", json!(code.code()));
            put("reset", json!(code.name()));
        }
        Message::Error { code, detail } => {
            put("code", json!(code.code()));
            put("error", json!(code.name()));
            if !detail.is_empty() {
                put("detail", json!(detail));
            }
        }
        Message::MtData2(data) => put("items", items_json(data)),
        Message::Other { payload, .. } => put("payload", json!(payload)),
        _ => {}
    }
}

fn baud_fields(b: BaudRate, put: &mut dyn FnMut(&str, Value)) {
    put("code", json!(b.code()));
    put("baud_bps", json!(b.bits_per_s()));
}

fn outputs_json(cfg: &OutputConfiguration) -> Value {
    let outputs: Vec<Value> = cfg
        .settings()
        .iter()
        .map(|s| {
            let mut o = Map::new();
            o.insert("xdi".into(), json!(hex16(s.xdi.0)));
            format_fields(s.xdi, &mut o);
            let rate = match s.rate {
                OutputRate::Hz(hz) => json!(hz),
                OutputRate::EveryPacket => json!("every_packet"),
            };
            o.insert("rate_hz".into(), rate);
            Value::Object(o)
        })
        .collect();
    Value::Array(outputs)
}

/// `item` name, and `precision`/`frame` for float items, as the XDI selects them.
fn format_fields(xdi: Xdi, o: &mut Map<String, Value>) {
    match xdi.data_type() {
        Some(ty) => {
            o.insert("item".into(), json!(ty.name()));
            if matches!(
                ty.layout(),
                dyret_firmware_protocol::xbus::mtdata2::Layout::Floats(_)
            ) {
                o.insert("precision".into(), json!(xdi.precision().name()));
                if let Some(frame) = xdi.frame() {
                    o.insert("frame".into(), json!(frame.name()));
                }
            }
        }
        None => {
            let name = DataType::from_type_id(xdi.type_id()).map_or("unknown", DataType::name);
            o.insert("item".into(), json!(name));
        }
    }
}

fn items_json(data: &MtData2<'_>) -> Value {
    let items: Vec<Value> = data
        .raw_items()
        .map(|raw| {
            let mut o = Map::new();
            match raw.decode() {
                Ok(item) => item_fields(&item, &mut o),
                Err(e) => {
                    let name =
                        DataType::from_type_id(raw.xdi.type_id()).map_or("unknown", DataType::name);
                    o.insert("item".into(), json!(name));
                    o.insert("xdi".into(), json!(hex16(raw.xdi.0)));
                    o.insert("error".into(), json!(e.to_string()));
                    o.insert("data".into(), json!(raw.data));
                }
            }
            Value::Object(o)
        })
        .collect();
    Value::Array(items)
}

fn item_fields(item: &Item<'_>, o: &mut Map<String, Value>) {
    let name = item.data_type().map_or("unknown", DataType::name);
    o.insert("item".into(), json!(name));
    o.insert("xdi".into(), json!(hex16(item.xdi().0)));
    match item.value() {
        ItemValue::Floats {
            values,
            precision,
            frame,
        } => {
            o.insert("precision".into(), json!(precision.name()));
            o.insert("frame".into(), json!(frame.name()));
            let vals: Vec<Value> = values.iter().map(|&v| float_json(v, precision)).collect();
            o.insert("value".into(), Value::Array(vals));
        }
        ItemValue::Unsigned(v) => {
            o.insert("value".into(), json!(v));
        }
        ItemValue::UtcTime(t) => {
            o.insert(
                "value".into(),
                json!({
                    "year": t.year, "month": t.month, "day": t.day,
                    "hour": t.hour, "minute": t.minute, "second": t.second,
                    "nanoseconds": t.nanoseconds, "flags": t.flags,
                }),
            );
        }
        ItemValue::Raw(data) => {
            o.insert("data".into(), json!(data));
        }
    }
}

/// A float as JSON: f32 values printed with the shortest digits that round-trip as f32 (so the output
/// reads `-0.43086988`, not `-0.4308698773384094`); NaN and infinities become `null`.
fn float_json(v: f64, precision: Precision) -> Value {
    let v = match precision {
        Precision::F32 => (v as f32).to_string().parse::<f64>().unwrap_or(v),
        _ => v,
    };
    json!(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|b| u8::from_str_radix(b, 16).unwrap())
            .collect()
    }

    fn run(bytes: &[u8]) -> Vec<Value> {
        let mut out = Vec::new();
        decode_all(bytes, &mut |v| out.push(v));
        out
    }

    const VECTOR_A: &str = "FA FF 36 31 10 20 02 DF C5 10 60 04 00 45 9D A0 40 20 0C BE DC 9A FA 3F 54 9F 37 41 1C BB 70 80 20 0C BB AA 5C 80 3B 8C 55 01 BB 81 33 00 E0 20 04 00 00 00 81 45";
    const VECTOR_B: &str = "FA FF 36 26 10 20 02 46 82 10 60 04 01 C4 FC 3E 20 10 10 3F 71 CE 6C BE A5 6B CF 3C 61 3B D8 BD 69 1D 25 E0 20 04 00 40 00 03 12";
    const VECTOR_C: &str = "FA FF C0 28 10 20 FF FF 10 60 FF FF 20 10 00 64 40 20 01 90 80 20 01 90 C0 20 00 64 E0 20 FF FF 50 42 00 64 50 22 00 64 D0 12 00 64 73";

    fn expected_vector_a(offset: u64) -> Value {
        json!({
            "kind": "frame", "offset": offset, "length": 54, "mid": 54, "message": "mtdata2",
            "items": [
                {"item": "packet_counter", "xdi": "0x1020", "value": 57285},
                {"item": "sample_time_fine", "xdi": "0x1060", "value": 4562336},
                {"item": "acceleration", "xdi": "0x4020", "precision": "f32", "frame": "enu",
                 "value": [-0.43086988, 0.8305544, 9.795761]},
                {"item": "rate_of_turn", "xdi": "0x8020", "precision": "f32", "frame": "enu",
                 "value": [-0.005199015, 0.004282594, -0.0039428473]},
                {"item": "status_word", "xdi": "0xE020", "value": 129},
            ]
        })
    }

    #[test]
    fn vector_a_json() {
        assert_eq!(run(&hex(VECTOR_A)), vec![expected_vector_a(0)]);
        // Field order is stable (preserve_order) and pleasant to read.
        let line = serde_json::to_string(&run(&hex(VECTOR_A))[0]).unwrap();
        assert!(line.starts_with(r#"{"kind":"frame","offset":0,"length":54,"mid":54,"message":"mtdata2","items":[{"item":"packet_counter""#), "{line}");
    }

    #[test]
    fn vector_b_json() {
        let out = run(&hex(VECTOR_B));
        assert_eq!(out.len(), 1);
        let items = &out[0]["items"];
        assert_eq!(
            items[0],
            json!({"item": "packet_counter", "xdi": "0x1020", "value": 18050})
        );
        assert_eq!(items[1]["value"], json!(29686846));
        assert_eq!(items[2]["item"], json!("quaternion"));
        let q: Vec<f64> = items[2]["value"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for (v, r) in q.iter().zip([0.944556, -0.323088, 0.013747, -0.056913]) {
            assert!((v - r).abs() <= 5e-7, "{v} vs {r}");
        }
        assert_eq!(items[3]["value"], json!(0x0040_0003));
    }

    #[test]
    fn vector_c_json() {
        let out = run(&hex(VECTOR_C));
        assert_eq!(out.len(), 1);
        let m = &out[0];
        assert_eq!(m["mid"], json!(0xC0));
        assert_eq!(m["message"], json!("set_output_configuration"));
        let outputs = m["outputs"].as_array().unwrap();
        assert_eq!(outputs.len(), 10);
        assert_eq!(
            outputs[0],
            json!({"xdi": "0x1020", "item": "packet_counter", "rate_hz": "every_packet"})
        );
        assert_eq!(
            outputs[3],
            json!({"xdi": "0x4020", "item": "acceleration", "precision": "f32", "frame": "enu", "rate_hz": 400})
        );
        assert_eq!(
            outputs[7],
            json!({"xdi": "0x5042", "item": "lat_lon", "precision": "fp16.32", "frame": "enu", "rate_hz": 100})
        );
    }

    #[test]
    fn noisy_stream_json() {
        // Garbage, a false frame whose length swallows a real one, a corrupted frame, vector A at the end.
        let real = hex("FA FF 31 00 D0");
        let mut s = vec![0x00, 0x13, 0x37];
        s.extend_from_slice(&[0xFA, 0xFF, 0x36, 10]);
        s.extend_from_slice(&real);
        s.extend_from_slice(&[0x11; 6]);
        let mut bad = hex("FA FF 42 01 04 BA");
        bad[4] = 0x05;
        s.extend_from_slice(&bad);
        let a_at = s.len() as u64;
        s.extend_from_slice(&hex(VECTOR_A));
        let out = run(&s);
        let kinds: Vec<(&str, u64)> = out
            .iter()
            .map(|v| (v["kind"].as_str().unwrap(), v["offset"].as_u64().unwrap()))
            .collect();
        assert_eq!(
            kinds,
            vec![
                ("dropped", 0),
                ("dropped", 3),
                ("dropped", 4),
                ("frame", 7),
                ("dropped", 12),
                ("dropped", 18),
                ("dropped", 19),
                ("frame", a_at),
            ]
        );
        assert_eq!(
            out[0],
            json!({"kind": "dropped", "offset": 0, "length": 3, "reason": "garbage", "bytes": [0, 0x13, 0x37]})
        );
        assert_eq!(out[1]["reason"], json!("bad_checksum"));
        assert_eq!(out[1]["bytes"], json!([0xFA]));
        assert_eq!(
            out[2],
            json!({"kind": "dropped", "offset": 4, "length": 3, "reason": "garbage", "bytes": [0xFF, 0x36, 10]})
        );
        assert_eq!(out[3]["message"], json!("go_to_config_ack"));
        assert_eq!(out[4]["length"], json!(6));
        assert_eq!(out[5]["reason"], json!("bad_checksum"));
        assert_eq!(out[6]["length"], json!(5));
        assert_eq!(out[7], expected_vector_a(a_at));
    }

    #[test]
    fn error_and_truncated_tail_json() {
        let mut s = hex("FA FF 42 01 04 BA");
        s.extend_from_slice(&[0xFA, 0xFF, 0x10]);
        let out = run(&s);
        assert_eq!(
            out[0],
            json!({"kind": "frame", "offset": 0, "length": 6, "mid": 0x42, "message": "error", "code": 4, "error": "invalid_message"})
        );
        assert_eq!(out[1]["reason"], json!("truncated"));
        assert_eq!(
            out[2],
            json!({"kind": "dropped", "offset": 7, "length": 2, "reason": "garbage", "bytes": [0xFF, 0x10]})
        );
    }
}
