//! One exchange on the wire, sans the instruction: encode, send, wait for the expected replies
//! until a deadline derived from the wire time and the devices' Return Delay Times, and file each
//! status event (the stream decoder pump).

use super::*;

impl<T: Transport> DynamixelBus<T> {
    /// Wire time of `bytes` at the transport's baud rate.
    pub(super) fn wire(&self, bytes: usize) -> Duration {
        wire_time(bytes, self.transport.baud_rate())
    }

    pub(super) fn return_delay_for_deadline(&self, id: u8) -> Duration {
        self.profile(id).return_delay.unwrap_or(MAX_RETURN_DELAY)
    }

    /// The most wire bytes a status with `params` parameter bytes can take (stuffing can insert one
    /// byte per three of error byte + parameters).
    pub(super) fn max_status_bytes(params: usize) -> usize {
        STATUS_OVERHEAD + params + (params + 1) / 3
    }

    // ----- transaction plumbing -----

    /// Ready for a new transaction: late bytes of earlier ones are discarded (and counted).
    pub(super) fn begin(&mut self) -> Result<(), BusError> {
        self.transport.clear_input()?;
        self.decoder.finish();
        while let Some(event) = self.decoder.next_event() {
            if matches!(event, Event::Packet { .. }) {
                self.stats.unexpected_packets += 1;
            }
        }
        Ok(())
    }

    /// Sends `self.tx[..len]`; returns the transport time just before sending.
    pub(super) fn send(&mut self, len: usize) -> Result<Duration, BusError> {
        let start = self.transport.now();
        let bytes = self
            .tx
            .get(..len)
            .ok_or(BusError::Request("instruction longer than the buffer"))?;
        self.transport.write_all(bytes)?;
        self.stats.transactions += 1;
        self.stats.bytes_written += len as u64;
        self.sent_until = start + wire_time(len, self.transport.baud_rate());
        Ok(start)
    }

    /// Waits until the last instruction sent has left the wire, so that every device on the bus
    /// has it when this returns (what an e-stop confirms). Bytes arriving meanwhile are dropped:
    /// after an unanswered instruction none belong to anything.
    ///
    /// # Errors
    /// The transport failed.
    pub fn wait_sent(&mut self) -> Result<(), BusError> {
        // Out of this machine's output queue first (a serial port's write returns once queued).
        self.transport.drain()?;
        // A few µs past the last stop bit, for the device to take the packet in.
        let until = self.sent_until + Duration::from_micros(10);
        let mut scratch = [0u8; 64];
        // Bounded: each read either waits out the rest or returns a byte that shortens it.
        for _ in 0..1024 {
            let now = self.transport.now();
            if now >= until {
                break;
            }
            if self.transport.read(&mut scratch, until - now)? == 0 {
                break;
            }
        }
        Ok(())
    }

    /// Encodes with `encode` into the reusable buffer, growing it if the packet does not fit.
    pub(super) fn encode(
        &mut self,
        mut encode: impl FnMut(&mut [u8]) -> Result<usize, EncodeError>,
    ) -> Result<usize, BusError> {
        loop {
            match encode(self.tx.as_mut_slice()) {
                Err(EncodeError::BufferTooSmall) if self.tx.len() < 1 << 17 => {
                    let n = self.tx.len() * 2;
                    self.tx.resize(n, 0);
                }
                other => return other.map_err(BusError::from),
            }
        }
    }

    /// One device, one reply expected: sends `self.tx[..len]` (re-sending on retry), waits for the
    /// status of `id` with `params` parameter bytes. The result is in `self.single.entries[0]`.
    ///
    /// `optional`: a missing reply is not an error (a write that changes the Status Return Level).
    pub(super) fn single(
        &mut self,
        id: u8,
        len: usize,
        address: u16,
        params: u16,
        retries: u8,
        optional: bool,
    ) -> Result<(), BusError> {
        let reply_bytes = Self::max_status_bytes(usize::from(params));
        let mut attempt = 0u8;
        loop {
            self.begin()?;
            self.single.clear();
            self.single.push(id, address, params);
            let start = self.send(len)?;
            let deadline = start
                + self.wire(len + reply_bytes)
                + self.return_delay_for_deadline(id)
                + self.config.usb_margin;
            self.collect_multi(deadline, false)?;
            let Some(entry) = self.single.entries.first() else {
                return Err(BusError::Request("internal: no entry"));
            };
            let failed = entry.error.as_ref().is_some_and(BusError::is_retryable);
            if failed && optional && matches!(entry.error, Some(BusError::Timeout { .. })) {
                // Silence was one of the two expected outcomes: not a timeout.
                self.stats.timeouts = self.stats.timeouts.saturating_sub(1);
                if let Some(e) = self.single.entries.first_mut() {
                    e.error = None;
                    e.data = Some(0..0);
                }
                return Ok(());
            }
            if failed && attempt < retries {
                attempt += 1;
                self.stats.retries += 1;
                continue;
            }
            return Ok(());
        }
    }

    /// Receives status packets for the pending entries of `self.single` (`use_multi` false) or
    /// `self.multi` until all are in or the deadline passes, extending it for devices that may be
    /// waiting their turn behind a silent one. Marks the rest Timeout or Corrupt.
    pub(super) fn collect_multi(
        &mut self,
        deadline: Duration,
        use_multi: bool,
    ) -> Result<(), BusError> {
        let Self {
            transport,
            decoder,
            chunk,
            stats,
            single,
            multi,
            config,
            profiles,
            ..
        } = self;
        let store = if use_multi { multi } else { single };
        let mut last_received: Option<usize> = None;
        let mut deadline = deadline;
        let received = |s: &Store| s.entries.len() - s.pending_count();
        for round in 0..=store.entries.len() {
            let before = received(store);
            let complete = pump(
                transport,
                decoder,
                chunk,
                stats,
                deadline,
                &mut |event, stats| {
                    on_status_event(store, event, stats, &mut last_received);
                    store.pending_count() == 0
                },
            )?;
            if complete {
                break;
            }
            // A device that waits for a silent predecessor answers after the turn timeout. Worth
            // waiting for only if a device is pending behind the first missing one, and (after the
            // first extension) the last extension brought a reply.
            let progressed = received(store) > before;
            if store.pending_count() < 2
                || config.turn_timeout.is_zero()
                || (round > 0 && !progressed)
            {
                break;
            }
            let baud = transport.baud_rate();
            let mut extra = config.turn_timeout + config.usb_margin;
            for e in store.entries.iter().filter(|e| e.pending) {
                extra += wire_time(Self::max_status_bytes(usize::from(e.length)), baud);
                extra += profiles
                    .get(usize::from(e.id))
                    .and_then(|p| p.return_delay)
                    .unwrap_or(MAX_RETURN_DELAY);
            }
            deadline = transport.now().max(deadline) + extra;
        }
        if store.pending_count() > 0 {
            // Give a packet cut short its verdict (truncated) so its entry is marked corrupt.
            decoder.finish();
            while let Some(event) = decoder.next_event() {
                on_status_event(store, event, stats, &mut last_received);
            }
        }
        for i in 0..store.entries.len() {
            let Some(e) = store.entries.get(i) else {
                continue;
            };
            if !e.pending {
                continue;
            }
            let id = e.id;
            let expected = usize::from(e.length);
            let error = match (e.wrong_length, e.drop_hint) {
                (Some(got), _) => {
                    stats.corrupt += 1;
                    BusError::Corrupt {
                        id,
                        reason: CorruptReason::WrongLength { expected, got },
                    }
                }
                (None, Some(reason)) => {
                    stats.corrupt += 1;
                    BusError::Corrupt {
                        id,
                        reason: CorruptReason::Dropped(reason),
                    }
                }
                (None, None) => {
                    stats.timeouts += 1;
                    BusError::Timeout { id }
                }
            };
            store.fail(i, StatusError::OK, error);
        }
        Ok(())
    }

    /// For entries of `self.multi` with the alert bit, reads Hardware Error Status (if configured)
    /// and turns them into [`BusError::HardwareAlert`] (the data stays available as raw data).
    pub(super) fn resolve_multi_alerts(&mut self) -> Result<(), BusError> {
        for i in 0..self.multi.entries.len() {
            let Some(e) = self.multi.entries.get(i) else {
                continue;
            };
            if e.error.is_some() || !e.status.alert() {
                continue;
            }
            let id = e.id;
            let bits = self.alert_bits(id)?;
            if let Some(e) = self.multi.entries.get_mut(i) {
                e.error = Some(BusError::HardwareAlert { id, bits });
            }
        }
        Ok(())
    }

    /// Hardware Error Status of `id` after an alert (`None` if not configured, unknown or unreadable).
    pub(super) fn alert_bits(&mut self, id: u8) -> Result<Option<u8>, BusError> {
        if !self.config.read_alert_bits {
            return Ok(None);
        }
        let model = match self.profile(id).model {
            Some(m) => Some(m),
            None => match self.ping(id) {
                Ok(info) => Some(info.model()),
                Err(BusError::Transport(e)) => return Err(BusError::Transport(e)),
                Err(_) => None,
            },
        };
        let Some(address) = model.and_then(DeviceModel::hardware_error_address) else {
            return Ok(None);
        };
        match self.read_reply(id, address, 1) {
            Ok(reply) => Ok(reply.data.first().copied()),
            Err(BusError::Transport(e)) => Err(BusError::Transport(e)),
            Err(_) => Ok(None),
        }
    }

    /// The single entry's outcome as a [`Reply`] (alert kept as a flag).
    pub(super) fn single_reply(&mut self) -> Result<Reply<'_>, BusError> {
        let Some(e) = self.single.entries.first_mut() else {
            return Err(BusError::Request("internal: no entry"));
        };
        if let Some(err) = e.error.take() {
            return Err(err);
        }
        let alert = e.status.alert();
        let data = e
            .data
            .clone()
            .and_then(|r| self.single.data.get(r))
            .unwrap_or(&[]);
        Ok(Reply { data, alert })
    }

    /// The single entry's outcome, an alert becoming [`BusError::HardwareAlert`].
    pub(super) fn single_checked(&mut self, id: u8) -> Result<(), BusError> {
        let alert = self.single_reply()?.alert;
        if alert {
            let bits = self.alert_bits(id)?;
            return Err(BusError::HardwareAlert { id, bits });
        }
        Ok(())
    }

    pub(super) fn check_answers(&self, id: u8, kind: ReplyKind) -> Result<bool, BusError> {
        if id == BROADCAST_ID {
            return Ok(false);
        }
        if id > MAX_DEVICE_ID {
            return Err(BusError::Encode(EncodeError::InvalidId(id)));
        }
        let level = self.profile(id).status_return_level;
        if kind == ReplyKind::Read && !kind.answered_at(level) {
            return Err(BusError::NoReplyAtLevel { id, level });
        }
        Ok(kind.answered_at(level))
    }

    // ----- ping and scan -----

    pub(super) fn multi_deadline(&self, start: Duration, tx_len: usize) -> Duration {
        let mut t = start + self.wire(tx_len) + self.config.usb_margin;
        for e in self.multi.entries.iter().filter(|e| e.pending) {
            t += self.wire(Self::max_status_bytes(usize::from(e.length)));
            t += self.return_delay_for_deadline(e.id);
        }
        t
    }
}

/// ID, error byte and parameters of a status packet.
pub(super) fn status_parts<'a>(packet: &Packet<'a>) -> Option<(u8, StatusError, &'a [u8])> {
    let status = packet.status_error()?;
    Some((packet.id(), status, packet.params()))
}

/// Files one event of a transaction into `store`.
pub(super) fn on_status_event(
    store: &mut Store,
    event: Event<'_>,
    stats: &mut BusStats,
    last_received: &mut Option<usize>,
) {
    match event {
        Event::Packet { packet, .. } => {
            let Some((id, status, params)) = status_parts(&packet) else {
                // An instruction: the echo of our own on some adapters, or another host.
                stats.unexpected_packets += 1;
                return;
            };
            let Some(i) = store.pending_index(id) else {
                stats.unexpected_packets += 1;
                return;
            };
            *last_received = Some(last_received.map_or(i, |l| l.max(i)));
            if status.alert() {
                stats.alerts += 1;
            }
            let expected = store.entries.get(i).map_or(0, |e| usize::from(e.length));
            if status.number() != ErrorNumber::None {
                stats.status_errors += 1;
                store.fail(
                    i,
                    status,
                    BusError::Status {
                        id,
                        error: status.number(),
                        alert: status.alert(),
                    },
                );
            } else if params.len() != expected {
                // Not the reply awaited (a late reply to an earlier request, most likely): discard.
                stats.unexpected_packets += 1;
                if let Some(e) = store.entries.get_mut(i) {
                    e.wrong_length = Some(params.len());
                }
            } else {
                store.accept(i, status, params);
            }
        }
        Event::Dropped { reason, .. } => {
            // Replies come in request order: damaged bytes belong to the first device still pending
            // after the last one heard from.
            let from = last_received.map_or(0, |l| l + 1);
            if let Some(e) = store.entries.iter_mut().skip(from).find(|e| e.pending) {
                e.drop_hint.get_or_insert(reason);
            } else if let Some(e) = store.entries.iter_mut().find(|e| e.pending) {
                e.drop_hint.get_or_insert(reason);
            }
        }
    }
}

/// Splits a Fast Sync Read reply into `store`'s pending entries (request order).
pub(super) fn split_fast_reply(
    store: &mut Store,
    packet: &Packet<'_>,
    length: u16,
    count: usize,
    stats: &mut BusStats,
) {
    fn fail_pending(store: &mut Store, reason: CorruptReason, stats: &mut BusStats) {
        while let Some(i) = store.entries.iter().position(|e| e.pending) {
            let id = store.entries.get(i).map_or(0, |e| e.id);
            stats.corrupt += 1;
            store.fail(i, StatusError::OK, BusError::Corrupt { id, reason });
        }
    }
    let blocks = match packet.fast_sync_read_blocks(length, count) {
        Ok(b) => b,
        Err(e) => return fail_pending(store, CorruptReason::FastReply(e), stats),
    };
    for block in blocks {
        // Blocks come in request order; the first pending entry is the next one listed.
        let Some(i) = store.entries.iter().position(|e| e.pending) else {
            break;
        };
        let expected_id = store.entries.get(i).map_or(0, |e| e.id);
        match block {
            Err(e) => return fail_pending(store, CorruptReason::FastReply(e), stats),
            Ok(b) if b.id != expected_id => {
                stats.corrupt += 1;
                store.fail(
                    i,
                    b.error,
                    BusError::Corrupt {
                        id: expected_id,
                        reason: CorruptReason::FastBlockId {
                            expected: expected_id,
                            got: b.id,
                        },
                    },
                );
            }
            Ok(b) => {
                if b.error.alert() {
                    stats.alerts += 1;
                }
                if b.error.number() != ErrorNumber::None {
                    stats.status_errors += 1;
                    store.fail(
                        i,
                        b.error,
                        BusError::Status {
                            id: expected_id,
                            error: b.error.number(),
                            alert: b.error.alert(),
                        },
                    );
                } else {
                    store.accept(i, b.error, b.data);
                }
            }
        }
    }
}

/// Reads from `transport` into `decoder` until `on` returns true for an event (returns true) or the
/// deadline (transport time) passes (returns false).
pub(super) fn pump<T: Transport>(
    transport: &mut T,
    decoder: &mut StreamDecoder<DECODER_BYTES>,
    chunk: &mut [u8],
    stats: &mut BusStats,
    deadline: Duration,
    on: &mut dyn FnMut(Event<'_>, &mut BusStats) -> bool,
) -> Result<bool, TransportError> {
    while let Some(event) = decoder.next_event() {
        if on(event, stats) {
            return Ok(true);
        }
    }
    let mut idle = 0u32;
    loop {
        let now = transport.now();
        if now >= deadline {
            return Ok(false);
        }
        let n = transport.read(chunk, deadline - now)?;
        if n == 0 {
            idle += 1;
            if idle > MAX_IDLE_POLLS {
                return Ok(false);
            }
            continue;
        }
        idle = 0;
        stats.bytes_read += n as u64;
        let mut rest = chunk.get(..n).unwrap_or(&[]);
        while !rest.is_empty() {
            let taken = decoder.push(rest);
            rest = rest.get(taken..).unwrap_or(&[]);
            let mut any = false;
            while let Some(event) = decoder.next_event() {
                any = true;
                if on(event, stats) {
                    // Bytes after the awaited reply are stray; the next transaction clears them.
                    return Ok(true);
                }
            }
            if taken == 0 && !any {
                break;
            }
        }
    }
}
