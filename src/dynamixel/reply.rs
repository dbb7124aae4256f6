//! Reply storage reused across transactions, and the borrowed views handed to callers.

use std::ops::Range;

use dyret_firmware_protocol::control_table::Field;
use dyret_firmware_protocol::dynamixel::{DropReason, StatusError};

use super::error::BusError;

/// One awaited reply of a transaction.
#[derive(Debug)]
pub(crate) struct Entry {
    pub(crate) id: u8,
    pub(crate) address: u16,
    pub(crate) length: u16,
    /// Still waiting for it.
    pub(crate) pending: bool,
    /// The data of a valid status (also kept when `error` is a hardware alert).
    pub(crate) data: Option<Range<usize>>,
    /// The status error byte of the reply, if one arrived.
    pub(crate) status: StatusError,
    pub(crate) error: Option<BusError>,
    /// Bytes that were not a packet arrived during this entry's turn.
    pub(crate) drop_hint: Option<DropReason>,
    /// A status from this ID with the wrong parameter count was discarded (stale or damaged).
    pub(crate) wrong_length: Option<usize>,
}

/// Entries plus one data buffer; `clear` keeps the capacity, so steady-state ticks do not allocate.
#[derive(Debug, Default)]
pub(crate) struct Store {
    pub(crate) entries: Vec<Entry>,
    pub(crate) data: Vec<u8>,
}

impl Store {
    pub(crate) fn clear(&mut self) {
        self.entries.clear();
        self.data.clear();
    }

    pub(crate) fn push(&mut self, id: u8, address: u16, length: u16) {
        self.entries.push(Entry {
            id,
            address,
            length,
            pending: true,
            data: None,
            status: StatusError::OK,
            error: None,
            drop_hint: None,
            wrong_length: None,
        });
    }

    /// Index of the pending entry for `id`.
    pub(crate) fn pending_index(&self, id: u8) -> Option<usize> {
        self.entries.iter().position(|e| e.pending && e.id == id)
    }

    pub(crate) fn pending_count(&self) -> usize {
        self.entries.iter().filter(|e| e.pending).count()
    }

    /// Stores a valid reply's data for entry `i`.
    pub(crate) fn accept(&mut self, i: usize, status: StatusError, data: &[u8]) {
        let start = self.data.len();
        self.data.extend_from_slice(data);
        if let Some(e) = self.entries.get_mut(i) {
            e.pending = false;
            e.status = status;
            e.data = Some(start..start + data.len());
        }
    }

    pub(crate) fn fail(&mut self, i: usize, status: StatusError, error: BusError) {
        if let Some(e) = self.entries.get_mut(i) {
            e.pending = false;
            e.status = status;
            e.error = Some(error);
        }
    }

    pub(crate) fn data_of(&self, e: &Entry) -> Option<&[u8]> {
        e.data.clone().and_then(|r| self.data.get(r))
    }
}

/// The answer of one device to a single-device instruction, with the alert bit kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reply<'a> {
    /// The parameters of the status (read data; empty for a write).
    pub data: &'a [u8],
    /// The alert bit: the device has a hardware fault. The instruction was executed.
    pub alert: bool,
}

/// The outcome of a Sync Read, Fast Sync Read or Bulk Read: per device, its data or its error.
///
/// Borrowed from the bus (its buffers are reused by the next call).
#[derive(Debug)]
pub struct SyncReadResult<'a> {
    pub(crate) store: &'a Store,
}

impl<'a> SyncReadResult<'a> {
    /// Number of devices asked.
    #[must_use]
    pub fn len(&self) -> usize {
        self.store.entries.len()
    }

    /// Whether no device was asked.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.store.entries.is_empty()
    }

    /// Per device in request order: its ID and its data or error.
    pub fn iter(&self) -> impl Iterator<Item = (u8, Result<&'a [u8], &'a BusError>)> + '_ {
        let store = self.store;
        store.entries.iter().map(move |e| (e.id, outcome(store, e)))
    }

    /// The data or error of device `id` (`None` if it was not asked).
    #[must_use]
    pub fn get(&self, id: u8) -> Option<Result<&'a [u8], &'a BusError>> {
        let store = self.store;
        store
            .entries
            .iter()
            .find(|e| e.id == id)
            .map(|e| outcome(store, e))
    }

    /// The data of device `id` whenever a well-formed status carried it, even one with the alert bit
    /// (for which [`Self::get`] reports [`BusError::HardwareAlert`]).
    #[must_use]
    pub fn raw_data(&self, id: u8) -> Option<&'a [u8]> {
        let store = self.store;
        store
            .entries
            .iter()
            .find(|e| e.id == id)
            .and_then(|e| store.data_of(e))
    }

    /// A typed field from device `id`'s data (the field must lie inside the range read).
    pub fn field(&self, id: u8, field: &Field) -> Option<Result<i64, &'a BusError>> {
        let store = self.store;
        let e = store.entries.iter().find(|e| e.id == id)?;
        Some(match outcome(store, e) {
            Ok(data) => return field.decode_in(e.address, data).map(Ok),
            Err(err) => Err(err),
        })
    }

    /// Whether every device answered without error.
    #[must_use]
    pub fn all_ok(&self) -> bool {
        self.store.entries.iter().all(|e| e.error.is_none())
    }

    /// The errors, in request order.
    pub fn errors(&self) -> impl Iterator<Item = &'a BusError> + '_ {
        self.store.entries.iter().filter_map(|e| e.error.as_ref())
    }
}

fn outcome<'a>(store: &'a Store, e: &'a Entry) -> Result<&'a [u8], &'a BusError> {
    match (&e.error, store.data_of(e)) {
        (Some(err), _) => Err(err),
        (None, Some(d)) => Ok(d),
        // Unreachable after a finished transaction: every entry has data or an error.
        (None, None) => Ok(&[]),
    }
}
