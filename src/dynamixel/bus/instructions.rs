//! The Dynamixel 2.0 instructions as bus transactions: Ping, Read, Write, Reg Write, Action,
//! Reboot, Clear, Factory Reset, Sync and Bulk Read and Write, Fast Sync Read.

use super::exchange::{pump, split_fast_reply, status_parts};
use super::*;

impl<T: Transport> DynamixelBus<T> {
    /// Pings `id`: model number, firmware version and the alert bit (an alert is not an error here:
    /// a ping asks whether the device is there). Records the model.
    pub fn ping(&mut self, id: u8) -> Result<PingInfo, BusError> {
        if id > MAX_DEVICE_ID {
            return Err(BusError::Request(
                "ping one device at a time; use broadcast_ping",
            ));
        }
        let len = self.encode(|b| encode_ping(b, id))?;
        self.single(id, len, 0, 3, self.config.retry.ping, false)?;
        let reply = self.single_reply()?;
        let info = ping_info(reply.data, reply.alert).ok_or(BusError::Corrupt {
            id,
            reason: CorruptReason::WrongLength {
                expected: 3,
                got: reply.data.len(),
            },
        })?;
        if let Some(p) = self.profile_mut(id) {
            p.model = Some(info.model());
        }
        Ok(info)
    }

    /// Broadcast ping: every device that answers, sorted by ID. Listens for the whole window (see
    /// [`BusConfig::broadcast_ping_window`]): a device with a high ID may answer last. Records models.
    pub fn broadcast_ping(&mut self) -> Result<Vec<(u8, PingInfo)>, BusError> {
        self.begin()?;
        let len = self.encode(|b| encode_ping(b, BROADCAST_ID))?;
        let window = self.config.broadcast_ping_window.unwrap_or_else(|| {
            self.wire(IDS * Self::max_status_bytes(3)) + MAX_RETURN_DELAY * IDS as u32
        });
        let start = self.send(len)?;
        let deadline = start + self.wire(len) + window + self.config.usb_margin;
        let mut found: Vec<(u8, PingInfo)> = Vec::new();
        let Self {
            transport,
            decoder,
            chunk,
            stats,
            ..
        } = self;
        let mut on = |event: Event<'_>, stats: &mut BusStats| {
            if let Event::Packet { packet, .. } = event {
                match status_parts(&packet) {
                    Some((id, status, params)) if id <= MAX_DEVICE_ID => {
                        match ping_info(params, status.alert()) {
                            Some(info) if !found.iter().any(|(f, _)| *f == id) => {
                                found.push((id, info));
                            }
                            _ => stats.unexpected_packets += 1,
                        }
                    }
                    _ => stats.unexpected_packets += 1,
                }
            }
            false
        };
        pump(transport, decoder, chunk, stats, deadline, &mut on)?;
        found.sort_by_key(|(id, _)| *id);
        for &(id, info) in &found {
            if let Some(p) = self.profile_mut(id) {
                p.model = Some(info.model());
            }
        }
        Ok(found)
    }

    // ----- registers -----

    /// Reads `length` bytes at `address` of `id`. A status with the alert bit becomes
    /// [`BusError::HardwareAlert`]; use [`Self::read_reply`] to get the data anyway.
    pub fn read(&mut self, id: u8, address: u16, length: u16) -> Result<&[u8], BusError> {
        self.read_transaction(id, address, length)?;
        self.single_checked(id)?;
        Ok(self.single_reply()?.data)
    }

    /// Reads like [`Self::read`] but reports the alert bit in the [`Reply`] instead of as an error.
    pub fn read_reply(&mut self, id: u8, address: u16, length: u16) -> Result<Reply<'_>, BusError> {
        self.read_transaction(id, address, length)?;
        self.single_reply()
    }

    pub(super) fn read_transaction(
        &mut self,
        id: u8,
        address: u16,
        length: u16,
    ) -> Result<(), BusError> {
        if id > MAX_DEVICE_ID {
            return Err(BusError::Request("a read needs one device ID"));
        }
        if length == 0 || length > MAX_READ_BYTES {
            return Err(BusError::Request("read length must be 1..=1024"));
        }
        self.check_answers(id, ReplyKind::Read)?;
        let len = self.encode(|b| encode_read(b, id, address, length))?;
        self.single(id, len, address, length, self.config.retry.read, false)
    }

    /// Reads a typed field (sign-extended per the field).
    pub fn read_field(&mut self, id: u8, field: &Field) -> Result<i64, BusError> {
        let data = self.read(id, field.address, u16::from(field.size))?;
        field
            .decode(data)
            .ok_or(BusError::Request("field size is not 1, 2 or 4"))
    }

    pub(super) fn check_field(
        field: &Field,
        value: i64,
        out: &mut [u8; 4],
    ) -> Result<usize, BusError> {
        if field.access != Access::RW {
            return Err(BusError::ReadOnly { field: field.name });
        }
        field.encode(value, out).ok_or(BusError::OutOfRange {
            field: field.name,
            value,
            min: field.min,
            max: field.max,
        })
    }

    /// Writes a typed field after checking access and range (nothing is sent otherwise).
    pub fn write_field(&mut self, id: u8, field: &Field, value: i64) -> Result<(), BusError> {
        let mut bytes = [0u8; 4];
        let n = Self::check_field(field, value, &mut bytes)?;
        self.write(id, field.address, bytes.get(..n).unwrap_or(&[]))
    }

    /// Writes `data` at `address` of `id` (254: every device, no reply). At Status Return Level 1 or
    /// 0 no reply is awaited. An alert becomes [`BusError::HardwareAlert`] (the write was executed).
    ///
    /// A broadcast reaches the actuator board too, whose table differs from the servos' (MX 68,
    /// Status Return Level, is the board's Channel Enable\[4\]): prefer a Sync Write to the servo IDs.
    pub fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<(), BusError> {
        let answered = self.write_transaction(id, address, data, false)?;
        if answered {
            self.single_checked(id)?;
        }
        Ok(())
    }

    /// Writes like [`Self::write`] but reports the alert bit instead of failing on it. Returns
    /// `None` when no reply was awaited (broadcast or Status Return Level below 2).
    pub fn write_reply(
        &mut self,
        id: u8,
        address: u16,
        data: &[u8],
    ) -> Result<Option<Reply<'_>>, BusError> {
        if self.write_transaction(id, address, data, false)? {
            self.single_reply().map(Some)
        } else {
            Ok(None)
        }
    }

    /// Reg Write: like [`Self::write`], executed at the next [`Self::action`].
    pub fn reg_write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<(), BusError> {
        if self.write_transaction(id, address, data, true)? {
            self.single_checked(id)?;
        }
        Ok(())
    }

    /// Returns whether a reply was awaited (and is in `self.single`).
    pub(super) fn write_transaction(
        &mut self,
        id: u8,
        address: u16,
        data: &[u8],
        registered: bool,
    ) -> Result<bool, BusError> {
        let effects = self.write_effects(id, address, data);
        let answered = self.check_answers(id, ReplyKind::Write)?;
        let len = if registered {
            self.encode(|b| encode_reg_write(b, id, address, data))?
        } else {
            self.encode(|b| encode_write(b, id, address, data))?
        };
        if !answered {
            self.begin()?;
            self.send(len)?;
            if registered {
                return Ok(false);
            }
            if id == BROADCAST_ID {
                // Every device applies the bytes at its own model's addresses.
                for device in 0..=MAX_DEVICE_ID {
                    if self.profile(device).model.is_some() {
                        let mut e = self.write_effects(device, address, data);
                        e.new_id = None;
                        self.apply_effects(device, e);
                    }
                }
            } else {
                self.apply_effects(id, effects);
            }
            return Ok(false);
        }
        // A write that changes the reply rules may be answered under the old or the new ones.
        let optional =
            effects.status_return_level.is_some_and(|l| l < 2) || effects.new_id.is_some();
        // The reply may come after the old or the new Return Delay Time: wait for the longer.
        let old_delay = self.profile(id).return_delay;
        if let (Some(new), Some(p)) = (effects.return_delay, self.profile_mut(id)) {
            p.return_delay = Some(old_delay.unwrap_or(MAX_RETURN_DELAY).max(new));
        }
        let sent = self.single(id, len, address, 0, self.config.retry.write, optional);
        if let Some(p) = self.profile_mut(id) {
            p.return_delay = old_delay;
        }
        sent?;
        let ok = self
            .single
            .entries
            .first()
            .is_some_and(|e| e.error.is_none());
        if ok && !registered {
            self.apply_effects(id, effects);
        }
        Ok(true)
    }

    /// Action: executes registered writes on `id` (254: on every device, no reply).
    pub fn action(&mut self, id: u8) -> Result<(), BusError> {
        let len = self.encode(|b| encode_action(b, id))?;
        self.simple_instruction(id, len, true)
    }

    /// Sends an instruction whose status carries no parameters; waits only if it will be answered.
    pub(super) fn simple_instruction(
        &mut self,
        id: u8,
        len: usize,
        alert_is_error: bool,
    ) -> Result<(), BusError> {
        if !self.check_answers(id, ReplyKind::Write)? {
            self.begin()?;
            self.send(len)?;
            return Ok(());
        }
        self.single(id, len, 0, 0, self.config.retry.write, false)?;
        if alert_is_error {
            self.single_checked(id)
        } else {
            self.single_reply().map(|_| ())
        }
    }

    /// Reboot: the device restarts (RAM back to defaults, hardware errors re-evaluated; the only way
    /// to re-enable torque after a shutdown). An alert in the reply is expected and not an error.
    pub fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        let len = self.encode(|b| encode_reboot(b, id))?;
        self.simple_instruction(id, len, false)?;
        // Status Return Level is in RAM: back to its default.
        if id == BROADCAST_ID {
            self.assume_status_return_level(BROADCAST_ID, DEFAULT_STATUS_RETURN_LEVEL);
        } else if let Some(p) = self.profile_mut(id) {
            p.status_return_level = DEFAULT_STATUS_RETURN_LEVEL;
        }
        Ok(())
    }

    /// Clear with option `option` (0x01: multi-turn revolution count) and the protocol's key.
    pub fn clear(&mut self, id: u8, option: u8) -> Result<(), BusError> {
        let len = self.encode(|b| encode_clear(b, id, option))?;
        self.simple_instruction(id, len, true)
    }

    /// Factory Reset of one device (never broadcast). `confirm` must name `id`. Afterwards the bus
    /// forgets what it knew of `id` (its ID may have changed to the factory default).
    pub fn factory_reset(
        &mut self,
        id: u8,
        option: FactoryResetOption,
        confirm: FactoryResetConfirmation,
    ) -> Result<(), BusError> {
        if id > MAX_DEVICE_ID {
            return Err(BusError::Request("factory reset is refused for broadcast"));
        }
        if confirm.id != id {
            return Err(BusError::ConfirmationMismatch {
                id,
                confirmed: confirm.id,
            });
        }
        let len = self.encode(|b| encode_factory_reset(b, id, option))?;
        let result = self.simple_instruction(id, len, false);
        if let Some(p) = self.profile_mut(id) {
            *p = Profile {
                model: p.model,
                ..Profile::default()
            };
        }
        result
    }

    // ----- many devices -----

    /// Sync Write of `length` bytes at `address`: one `(id, data)` per device, no reply.
    pub fn sync_write(
        &mut self,
        address: u16,
        length: u16,
        entries: &[(u8, &[u8])],
    ) -> Result<(), BusError> {
        let len = self.encode(|b| encode_sync_write(b, address, length, entries))?;
        self.begin()?;
        self.send(len)?;
        for &(id, data) in entries {
            self.note_write(id, address, data);
        }
        Ok(())
    }

    /// Sync Write of one typed field: `(id, raw value)` per device, each checked against the field.
    pub fn sync_write_field(
        &mut self,
        field: &Field,
        values: &[(u8, i64)],
    ) -> Result<(), BusError> {
        for &(_, v) in values {
            Self::check_field(field, v, &mut [0; 4])?;
        }
        let size = usize::from(field.size);
        let len = self.encode(|b| {
            let mut w = PacketWriter::instruction(b, BROADCAST_ID, Instruction::SyncWrite)?;
            w.push_u16(field.address)?.push_u16(u16::from(field.size))?;
            for &(id, value) in values {
                if id > MAX_DEVICE_ID {
                    return Err(EncodeError::InvalidId(id));
                }
                let bytes = value.to_le_bytes();
                w.push(&[id])?.push(bytes.get(..size).unwrap_or(&[]))?;
            }
            w.finish()
        })?;
        self.begin()?;
        self.send(len)?;
        for &(id, value) in values {
            let bytes = value.to_le_bytes();
            self.note_write(id, field.address, bytes.get(..size).unwrap_or(&[]));
        }
        Ok(())
    }

    /// Bulk Write: a different range per device, no reply.
    pub fn bulk_write(&mut self, entries: &[BulkWriteEntry<'_>]) -> Result<(), BusError> {
        let len = self.encode(|b| encode_bulk_write(b, entries))?;
        self.begin()?;
        self.send(len)?;
        for e in entries {
            self.note_write(e.id, e.address, e.data);
        }
        Ok(())
    }

    /// Fills `self.multi` with the entries and `self.ids` with the IDs to put in the request,
    /// failing at once (per ID) the devices that will not answer (Status Return Level 0).
    pub(super) fn prepare_multi(
        &mut self,
        entries: impl Iterator<Item = (u8, u16, u16)>,
    ) -> Result<(), BusError> {
        self.multi.clear();
        self.ids.clear();
        for (id, address, length) in entries {
            if id > MAX_DEVICE_ID {
                return Err(BusError::Encode(EncodeError::InvalidId(id)));
            }
            if length == 0 || length > MAX_READ_BYTES {
                return Err(BusError::Request("read length must be 1..=1024"));
            }
            if self.multi.entries.iter().any(|e| e.id == id) {
                return Err(BusError::Request("an ID is listed twice"));
            }
            self.multi.push(id, address, length);
            let level = self.profile(id).status_return_level;
            if ReplyKind::Read.answered_at(level) {
                self.ids.push(id);
            } else {
                let i = self.multi.entries.len() - 1;
                self.multi
                    .fail(i, StatusError::OK, BusError::NoReplyAtLevel { id, level });
            }
        }
        Ok(())
    }

    /// Sync Read of `length` bytes at `address` from each of `ids`. Never fails because of one
    /// device: each gets its data or its error (timeout, corrupt, status, hardware alert).
    pub fn sync_read(
        &mut self,
        address: u16,
        length: u16,
        ids: &[u8],
    ) -> Result<SyncReadResult<'_>, BusError> {
        self.prepare_multi(ids.iter().map(|&id| (id, address, length)))?;
        self.run_sync_read(address, length)?;
        for _ in 0..self.config.retry.sync_read {
            if !self.retry_failed_multi(|bus, ids| {
                let len = bus.encode(|b| encode_sync_read(b, address, length, ids))?;
                Ok(len)
            })? {
                break;
            }
        }
        self.resolve_multi_alerts()?;
        Ok(SyncReadResult { store: &self.multi })
    }

    pub(super) fn run_sync_read(&mut self, address: u16, length: u16) -> Result<(), BusError> {
        if self.ids.is_empty() {
            return Ok(());
        }
        let ids = std::mem::take(&mut self.ids);
        let len = self.encode(|b| encode_sync_read(b, address, length, &ids));
        self.ids = ids;
        let len = len?;
        self.begin()?;
        let start = self.send(len)?;
        let deadline = self.multi_deadline(start, len);
        self.collect_multi(deadline, true)
    }

    /// Re-requests the entries of `self.multi` that timed out or came corrupt. Returns whether any
    /// were re-requested.
    pub(super) fn retry_failed_multi(
        &mut self,
        mut encode: impl FnMut(&mut Self, &[u8]) -> Result<usize, BusError>,
    ) -> Result<bool, BusError> {
        self.ids.clear();
        for e in &mut self.multi.entries {
            if e.error.as_ref().is_some_and(BusError::is_retryable) {
                e.error = None;
                e.pending = true;
                e.drop_hint = None;
                e.wrong_length = None;
                self.ids.push(e.id);
            }
        }
        if self.ids.is_empty() {
            return Ok(false);
        }
        self.stats.retries += 1;
        let ids = std::mem::take(&mut self.ids);
        let len = encode(self, &ids);
        self.ids = ids;
        let len = len?;
        self.begin()?;
        let start = self.send(len)?;
        let deadline = self.multi_deadline(start, len);
        self.collect_multi(deadline, true)?;
        Ok(true)
    }

    /// Bulk Read: a different range per device, one reply each; per-device outcomes as for Sync Read.
    pub fn bulk_read(&mut self, entries: &[BulkReadEntry]) -> Result<SyncReadResult<'_>, BusError> {
        self.prepare_multi(entries.iter().map(|e| (e.id, e.address, e.length)))?;
        if !self.ids.is_empty() {
            let ids = std::mem::take(&mut self.ids);
            let len = self.encode(|b| encode_bulk_read_answering(b, entries, &ids));
            self.ids = ids;
            let len = len?;
            self.begin()?;
            let start = self.send(len)?;
            let deadline = self.multi_deadline(start, len);
            self.collect_multi(deadline, true)?;
        }
        for _ in 0..self.config.retry.sync_read {
            if !self.retry_failed_multi(|bus, ids| {
                bus.encode(|b| encode_bulk_read_answering(b, entries, ids))
            })? {
                break;
            }
        }
        self.resolve_multi_alerts()?;
        Ok(SyncReadResult { store: &self.multi })
    }

    /// Fast Sync Read: one reply packet for all `ids`. If the reply does not come or cannot be split,
    /// every device gets that error (no fallback; see [`Self::sync_read_auto`]).
    pub fn fast_sync_read(
        &mut self,
        address: u16,
        length: u16,
        ids: &[u8],
    ) -> Result<SyncReadResult<'_>, BusError> {
        self.prepare_multi(ids.iter().map(|&id| (id, address, length)))?;
        self.run_fast_sync_read(address, length)?;
        self.resolve_multi_alerts()?;
        Ok(SyncReadResult { store: &self.multi })
    }

    /// Whether the fast attempt delivered every entry it asked for (no timeout/corrupt).
    pub(super) fn run_fast_sync_read(
        &mut self,
        address: u16,
        length: u16,
    ) -> Result<bool, BusError> {
        if self.ids.is_empty() {
            return Ok(true);
        }
        let ids = std::mem::take(&mut self.ids);
        let len = self.encode(|b| encode_fast_sync_read(b, address, length, &ids));
        let count = ids.len();
        self.ids = ids;
        let len = len?;
        self.begin()?;
        let start = self.send(len)?;
        // One packet: 8 header bytes + (ERR ID data CRC) per device, never stuffed.
        let mut deadline =
            start + self.wire(len + 8 + count * (usize::from(length) + 4)) + self.config.usb_margin;
        for &id in &self.ids {
            deadline += self.return_delay_for_deadline(id);
        }
        let Self {
            transport,
            decoder,
            chunk,
            stats,
            multi,
            ..
        } = self;
        let mut drop_hint: Option<DropReason> = None;
        let mut on = |event: Event<'_>, stats: &mut BusStats| match event {
            Event::Packet { packet, .. } => {
                if packet.is_status() && packet.id() == BROADCAST_ID {
                    split_fast_reply(multi, &packet, length, count, stats);
                    true
                } else {
                    stats.unexpected_packets += 1;
                    false
                }
            }
            Event::Dropped { reason, .. } => {
                drop_hint.get_or_insert(reason);
                false
            }
        };
        let complete = pump(transport, decoder, chunk, stats, deadline, &mut on)?;
        if !complete {
            decoder.finish();
            while let Some(event) = decoder.next_event() {
                on(event, stats);
            }
        }
        let mut all_ok = true;
        for i in 0..multi.entries.len() {
            let Some(e) = multi.entries.get(i) else {
                continue;
            };
            if !e.pending {
                if matches!(e.error, Some(BusError::Corrupt { .. })) {
                    all_ok = false;
                }
                continue;
            }
            all_ok = false;
            let id = e.id;
            let error = match drop_hint {
                Some(reason) => {
                    stats.corrupt += 1;
                    BusError::Corrupt {
                        id,
                        reason: CorruptReason::Dropped(reason),
                    }
                }
                None => {
                    stats.timeouts += 1;
                    BusError::Timeout { id }
                }
            };
            multi.fail(i, StatusError::OK, error);
        }
        Ok(all_ok)
    }

    /// Sync Read that uses Fast Sync Read when every listed device supports it.
    ///
    /// Devices not probed yet are probed with this very request: if the fast reply comes and
    /// splits, they are remembered as capable; if any stays silent or the reply is malformed, they
    /// are remembered as not capable. Whenever the fast attempt fails, the same data is fetched by
    /// a plain Sync Read, so the caller always gets per-device outcomes.
    pub fn sync_read_auto(
        &mut self,
        address: u16,
        length: u16,
        ids: &[u8],
    ) -> Result<SyncReadResult<'_>, BusError> {
        let mut use_fast = !ids.is_empty();
        let mut probing = false;
        for &id in ids {
            let p = self.profile(id);
            let may = p.model.is_none_or(DeviceModel::may_support_fast_read);
            match p.fast_sync_read {
                Some(false) => use_fast = false,
                None if !may => use_fast = false,
                None => probing = true,
                Some(true) => {}
            }
        }
        if use_fast {
            self.prepare_multi(ids.iter().map(|&id| (id, address, length)))?;
            let ok = self.run_fast_sync_read(address, length)?;
            if probing {
                for &id in ids {
                    if let Some(p) = self.profile_mut(id) {
                        if p.fast_sync_read.is_none() {
                            p.fast_sync_read = Some(ok);
                        }
                    }
                }
            }
            if ok {
                self.resolve_multi_alerts()?;
                return Ok(SyncReadResult { store: &self.multi });
            }
            self.stats.fast_fallbacks += 1;
        }
        self.sync_read(address, length, ids)
    }
}

/// Bulk Read of the `entries` whose ID is in `only`.
pub(super) fn encode_bulk_read_answering(
    buf: &mut [u8],
    entries: &[BulkReadEntry],
    only: &[u8],
) -> Result<usize, EncodeError> {
    if only.len() == entries.len() {
        return encode_bulk_read(buf, entries);
    }
    let mut w = PacketWriter::instruction(buf, BROADCAST_ID, Instruction::BulkRead)?;
    for e in entries.iter().filter(|e| only.contains(&e.id)) {
        w.push(&[e.id])?.push_u16(e.address)?.push_u16(e.length)?;
    }
    w.finish()
}

pub(super) fn ping_info(params: &[u8], alert: bool) -> Option<PingInfo> {
    match params {
        [lo, hi, fw] => Some(PingInfo {
            model_number: u16::from_le_bytes([*lo, *hi]),
            firmware_version: *fw,
            alert,
        }),
        _ => None,
    }
}
