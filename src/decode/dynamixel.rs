//! Dynamixel 2.0 bytes → JSON lines: one per packet (instruction or status), one per dropped span.
//!
//! A Fast Sync/Bulk Read reply can only be split into devices knowing the request, so the last Fast
//! request seen in the capture is remembered and used to split the next reply from ID 254.

use dyret_firmware_protocol::dynamixel::{
    DropReason, Event, FastBlocks, InstructionParams, Packet, StatusError, StreamDecoder,
};
use serde_json::{json, Map, Value};

use super::dropped_line;

/// Buffer of the sniffer's decoder: room for the longest packet LEN allows.
const CAPACITY: usize = 7 + u16::MAX as usize;

/// What a Fast read request asked for, to split its reply.
#[derive(Debug, Clone, PartialEq, Eq)]
enum FastRequest {
    Sync { length: u16, count: usize },
    Bulk { lengths: Vec<u16> },
}

/// A dropped span being merged: consecutive pieces with the same reason become one line.
struct PendingDrop {
    offset: u64,
    reason: DropReason,
    bytes: Vec<u8>,
}

/// Decodes a whole capture, calling `emit` with one JSON object per packet or dropped span.
pub fn decode_all(bytes: &[u8], emit: &mut dyn FnMut(Value)) {
    let mut decoder = Box::new(StreamDecoder::<CAPACITY>::new());
    let mut fast: Option<FastRequest> = None;
    let mut pending: Option<PendingDrop> = None;
    let mut handle = |event: Event<'_>, emit: &mut dyn FnMut(Value)| match event {
        Event::Dropped {
            offset,
            reason,
            bytes,
        } => {
            if let Some(p) = pending.as_mut() {
                if p.reason == reason && p.offset + p.bytes.len() as u64 == offset {
                    p.bytes.extend_from_slice(bytes);
                    return;
                }
            }
            if let Some(p) = pending.replace(PendingDrop {
                offset,
                reason,
                bytes: bytes.to_vec(),
            }) {
                emit(dropped_line(p.offset, p.reason.name(), &p.bytes));
            }
        }
        Event::Packet { offset, packet } => {
            if let Some(p) = pending.take() {
                emit(dropped_line(p.offset, p.reason.name(), &p.bytes));
            }
            emit(packet_json(offset, &packet, &mut fast));
        }
    };
    let mut rest = bytes;
    while !rest.is_empty() {
        let n = decoder.push(rest);
        rest = &rest[n..];
        while let Some(event) = decoder.next_event() {
            handle(event, emit);
        }
    }
    decoder.finish();
    while let Some(event) = decoder.next_event() {
        handle(event, emit);
    }
    if let Some(p) = pending.take() {
        emit(dropped_line(p.offset, p.reason.name(), &p.bytes));
    }
}

fn error_json(error: StatusError) -> Value {
    json!({ "alert": error.alert(), "number": error.number().number(), "name": error.number().name() })
}

/// One packet as JSON; remembers Fast requests in `fast` and uses them for the next Fast reply.
fn packet_json(offset: u64, packet: &Packet<'_>, fast: &mut Option<FastRequest>) -> Value {
    let mut m = Map::new();
    if let Some(error) = packet.status_error() {
        m.insert("kind".into(), "status".into());
        m.insert("offset".into(), offset.into());
        m.insert("id".into(), packet.id().into());
        m.insert("instruction".into(), "status".into());
        m.insert("error".into(), error_json(error));
        if packet.id() == dyret_firmware_protocol::dynamixel::BROADCAST_ID {
            fast_reply(packet, fast.take(), &mut m);
        } else {
            m.insert("data".into(), packet.params().into());
        }
        return Value::Object(m);
    }
    m.insert("kind".into(), "instruction".into());
    m.insert("offset".into(), offset.into());
    m.insert("id".into(), packet.id().into());
    let name = packet.instruction().map_or("unknown", |i| i.name());
    m.insert("instruction".into(), name.into());
    match packet.instruction_params() {
        Ok(params) => instruction_fields(params, fast, &mut m),
        Err(e) => {
            m.insert("code".into(), packet.instruction_code().into());
            m.insert("params_error".into(), e.to_string().into());
            m.insert("data".into(), packet.params().into());
        }
    }
    Value::Object(m)
}

fn instruction_fields(
    params: InstructionParams<'_>,
    fast: &mut Option<FastRequest>,
    m: &mut Map<String, Value>,
) {
    match params {
        InstructionParams::Ping | InstructionParams::Action | InstructionParams::Reboot => {}
        InstructionParams::Read { address, length } => {
            m.insert("address".into(), address.into());
            m.insert("length".into(), length.into());
        }
        InstructionParams::Write { address, data }
        | InstructionParams::RegWrite { address, data } => {
            m.insert("address".into(), address.into());
            m.insert("length".into(), data.len().into());
            m.insert("data".into(), data.into());
        }
        InstructionParams::FactoryReset { option } => {
            m.insert("option".into(), option.into());
        }
        InstructionParams::Clear { params } | InstructionParams::ControlTableBackup { params } => {
            if let Some((&option, key)) = params.split_first() {
                m.insert("option".into(), option.into());
                m.insert("data".into(), key.into());
            }
        }
        InstructionParams::SyncRead {
            fast: is_fast,
            address,
            length,
            ids,
        } => {
            m.insert("address".into(), address.into());
            m.insert("length".into(), length.into());
            m.insert("ids".into(), ids.into());
            if is_fast {
                *fast = Some(FastRequest::Sync {
                    length,
                    count: ids.len(),
                });
            }
        }
        InstructionParams::SyncWrite(entries) => {
            m.insert("address".into(), entries.address.into());
            m.insert("length".into(), entries.length.into());
            let devices: Vec<Value> = entries
                .map(|(id, data)| json!({ "id": id, "data": data }))
                .collect();
            m.insert("devices".into(), devices.into());
        }
        InstructionParams::BulkRead {
            fast: is_fast,
            entries,
        } => {
            let devices: Vec<Value> = entries
                .map(|e| json!({ "id": e.id, "address": e.address, "length": e.length }))
                .collect();
            if is_fast {
                *fast = Some(FastRequest::Bulk {
                    lengths: entries.map(|e| e.length).collect(),
                });
            }
            m.insert("devices".into(), devices.into());
        }
        InstructionParams::BulkWrite(entries) => {
            let devices: Vec<Value> = entries
                .map(|e| json!({ "id": e.id, "address": e.address, "length": e.data.len(), "data": e.data }))
                .collect();
            m.insert("devices".into(), devices.into());
        }
    }
}

/// Splits a reply from ID 254 by the remembered request, or shows its payload when that is impossible.
fn fast_reply(packet: &Packet<'_>, request: Option<FastRequest>, m: &mut Map<String, Value>) {
    let blocks = match &request {
        Some(FastRequest::Sync { length, count }) => packet.fast_sync_read_blocks(*length, *count),
        Some(FastRequest::Bulk { lengths }) => packet.fast_bulk_read_blocks(lengths),
        None => {
            m.insert(
                "note".into(),
                "fast read reply; its request is not in the capture".into(),
            );
            m.insert("data".into(), packet.params().into());
            return;
        }
    };
    match blocks {
        Ok(blocks) => {
            m.insert("devices".into(), fast_devices(blocks).into());
        }
        Err(e) => {
            m.insert(
                "note".into(),
                format!("fast read reply does not fit its request: {e}").into(),
            );
            m.insert("data".into(), packet.params().into());
        }
    }
}

fn fast_devices(blocks: FastBlocks<'_, '_>) -> Vec<Value> {
    blocks
        .map(|block| match block {
            Ok(b) => json!({ "id": b.id, "error": error_json(b.error), "data": b.data }),
            Err(e) => json!({ "block_error": e.to_string() }),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(hex: &str) -> Vec<Value> {
        let bytes = super::super::parse_hex(hex).unwrap();
        let mut out = Vec::new();
        decode_all(&bytes, &mut |v| out.push(v));
        out
    }

    fn keys(v: &Value) -> Vec<&str> {
        v.as_object().unwrap().keys().map(String::as_str).collect()
    }

    #[test]
    fn sync_read_and_its_replies() {
        let out = lines(
            "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA
             FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE",
        );
        assert_eq!(out.len(), 2);
        assert_eq!(
            out[0],
            json!({"kind":"instruction","offset":0,"id":254,"instruction":"sync_read","address":132,"length":4,"ids":[1,2]})
        );
        assert_eq!(
            keys(&out[0]),
            [
                "kind",
                "offset",
                "id",
                "instruction",
                "address",
                "length",
                "ids"
            ]
        );
        assert_eq!(
            out[1],
            json!({"kind":"status","offset":16,"id":2,"instruction":"status",
                   "error":{"alert":false,"number":0,"name":"none"},"data":[0x1F,0x08,0,0]})
        );
        assert_eq!(
            keys(&out[1]),
            ["kind", "offset", "id", "instruction", "error", "data"]
        );
    }

    #[test]
    fn fast_sync_read_reply_is_split_by_its_request() {
        let out = lines(
            "FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2
             FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E",
        );
        let devices = &out[1]["devices"];
        assert_eq!(devices.as_array().unwrap().len(), 3);
        assert_eq!(
            devices[1],
            json!({"id":7,"error":{"alert":false,"number":0,"name":"none"},"data":[0x1F,0x08,0,0]})
        );
        // Without the request the payload is shown as is.
        let out = lines("FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E");
        assert_eq!(out[0]["data"].as_array().unwrap().len(), 21);
        assert!(out[0]["note"].is_string());
    }

    #[test]
    fn writes_bulk_and_errors() {
        let out = lines(
            "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87
             FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68
             FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00 21 E7",
        );
        assert_eq!(
            out[0]["devices"],
            json!([{"id":1,"data":[150,0,0,0]},{"id":2,"data":[170,0,0,0]}])
        );
        assert_eq!(
            out[1]["devices"],
            json!([{"id":1,"address":32,"length":2,"data":[0xA0,0]},{"id":2,"address":31,"length":1,"data":[0x50]}])
        );
        assert_eq!(out[2]["data"], json!([0xFF, 0xFF, 0xFD, 0x00]));
        assert_eq!(out[2]["length"], 4);
    }

    #[test]
    fn dropped_spans_are_merged_and_reasoned() {
        // Garbage, a ping with a broken CRC, a good ping, then a cut-off packet at the end.
        let out = lines("13 37 00 FF FF FD 00 01 03 00 01 19 4F FF FF FD 00 01 03 00 01 19 4E FF FF FD 00 01 07");
        let kinds: Vec<&str> = out.iter().map(|v| v["kind"].as_str().unwrap()).collect();
        assert_eq!(kinds, ["dropped", "dropped", "instruction", "dropped"]);
        assert_eq!(
            out[0],
            json!({"kind":"dropped","offset":0,"length":3,"reason":"garbage","bytes":[0x13,0x37,0]})
        );
        assert_eq!(out[1]["reason"], "bad_crc");
        assert_eq!(
            (out[1]["offset"].as_u64(), out[1]["length"].as_u64()),
            (Some(3), Some(10))
        );
        assert_eq!(out[2]["offset"], 13);
        assert_eq!(out[3]["reason"], "truncated");
        assert_eq!(
            keys(&out[0]),
            ["kind", "offset", "length", "reason", "bytes"]
        );
    }

    #[test]
    fn status_error_with_alert() {
        // Status from ID 1 with error 0x87 (alert + access error), no params.
        let mut buf = [0u8; 16];
        let n = dyret_firmware_protocol::dynamixel::encode_status(
            &mut buf,
            1,
            StatusError::from_byte(0x87),
            &[],
        )
        .unwrap();
        let mut out = Vec::new();
        decode_all(&buf[..n], &mut |v| out.push(v));
        assert_eq!(
            out[0]["error"],
            json!({"alert":true,"number":7,"name":"access_error"})
        );
    }
}
