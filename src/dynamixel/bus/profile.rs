//! What the bus knows about each device ID: model, Status Return Level, Return Delay Time,
//! fast-read support — learnt from replies and writes, and used to set deadlines and to expect
//! (or not) a reply.

use super::*;

impl<T: Transport> DynamixelBus<T> {
    pub(super) fn profile(&self, id: u8) -> Profile {
        self.profiles
            .get(usize::from(id))
            .copied()
            .unwrap_or_default()
    }

    pub(super) fn profile_mut(&mut self, id: u8) -> Option<&mut Profile> {
        self.profiles.get_mut(usize::from(id))
    }

    /// The model learned from the last ping of `id`.
    pub fn model_of(&self, id: u8) -> Option<DeviceModel> {
        self.profile(id).model
    }

    /// Records the model of `id` without pinging it.
    pub fn assume_model(&mut self, id: u8, model: DeviceModel) {
        if let Some(p) = self.profile_mut(id) {
            p.model = Some(model);
        }
    }

    /// The Status Return Level the bus assumes for `id`.
    pub fn status_return_level(&self, id: u8) -> u8 {
        self.profile(id).status_return_level
    }

    /// Records the Status Return Level of `id` (0–2) without writing it (configured elsewhere);
    /// 254 sets it for every ID.
    pub fn assume_status_return_level(&mut self, id: u8, level: u8) {
        for (i, p) in self.profiles.iter_mut().enumerate() {
            if id == BROADCAST_ID || i == usize::from(id) {
                p.status_return_level = level.min(2);
            }
        }
    }

    /// The Return Delay Time the bus assumes for `id` (`None`: unknown, 508 µs is assumed).
    pub fn return_delay(&self, id: u8) -> Option<Duration> {
        self.profile(id).return_delay
    }

    /// Records the Return Delay Time of `id` without writing it.
    pub fn assume_return_delay(&mut self, id: u8, delay: Duration) {
        if let Some(p) = self.profile_mut(id) {
            p.return_delay = Some(delay.min(MAX_RETURN_DELAY));
        }
    }

    /// Whether Fast Sync Read has been found to work for `id` (`None`: not probed yet).
    pub fn fast_sync_read_support(&self, id: u8) -> Option<bool> {
        self.profile(id).fast_sync_read
    }

    /// Writes the Status Return Level of `id` (its model must be known: ping it first).
    pub fn set_status_return_level(&mut self, id: u8, level: u8) -> Result<(), BusError> {
        let address = self
            .model_for_write(id)?
            .status_return_level_address()
            .ok_or(BusError::Request(
                "status return level address unknown for this model",
            ))?;
        if level > 2 {
            return Err(BusError::Request("status return level must be 0, 1 or 2"));
        }
        self.write(id, address, &[level])
    }

    /// Writes the Return Delay Time of `id` (EEPROM: torque must be off), rounded down to 2 µs.
    pub fn set_return_delay(&mut self, id: u8, delay: Duration) -> Result<(), BusError> {
        let address = self
            .model_for_write(id)?
            .return_delay_address()
            .ok_or(BusError::Request(
                "return delay address unknown for this model",
            ))?;
        let units = u8::try_from(delay.as_micros() / 2)
            .ok()
            .filter(|&u| u <= 254)
            .ok_or(BusError::Request("return delay above 508 µs"))?;
        self.write(id, address, &[units])
    }

    pub(super) fn model_for_write(&self, id: u8) -> Result<DeviceModel, BusError> {
        if id == BROADCAST_ID {
            // The address differs between the servos and the board: a broadcast would hit the wrong
            // item on one of them.
            return Err(BusError::Request(
                "set each device (or Sync Write the servos), not broadcast",
            ));
        }
        self.profile(id)
            .model
            .ok_or(BusError::Request("model unknown: ping the device first"))
    }

    /// Pings `id` (if its model is not known yet) and reads its Return Delay Time and Status Return
    /// Level, so deadlines and reply expectations match the device.
    pub fn learn_timing(&mut self, id: u8) -> Result<DeviceModel, BusError> {
        let model = match self.profile(id).model {
            Some(m) => m,
            None => self.ping(id)?.model(),
        };
        if let (Some(rdt), Some(srl)) = (
            model.return_delay_address(),
            model.status_return_level_address(),
        ) {
            let delay = self.read_reply(id, rdt, 1)?.data.first().copied();
            let level = self.read_reply(id, srl, 1)?.data.first().copied();
            if let Some(p) = self.profile_mut(id) {
                if let Some(d) = delay {
                    p.return_delay = Some(Duration::from_micros(2 * u64::from(d)));
                }
                if let Some(l) = level {
                    p.status_return_level = l.min(2);
                }
            }
        }
        Ok(model)
    }

    // ----- deadlines -----

    /// What a write of `data` at `address` changes in the bus's record of device `id`.
    pub(super) fn write_effects(&self, id: u8, address: u16, data: &[u8]) -> WriteEffects {
        let model = if id == BROADCAST_ID {
            None
        } else {
            self.profile(id).model
        };
        let byte_at = |a: Option<u16>| -> Option<u8> {
            let a = a?;
            let off = usize::from(a.checked_sub(address)?);
            data.get(off).copied()
        };
        let model = model.unwrap_or(DeviceModel::Unknown(0));
        WriteEffects {
            status_return_level: byte_at(model.status_return_level_address()),
            return_delay: byte_at(model.return_delay_address())
                .map(|u| Duration::from_micros(2 * u64::from(u))),
            new_id: byte_at(model.id_address()),
        }
    }

    pub(super) fn apply_effects(&mut self, id: u8, effects: WriteEffects) {
        if !effects.any() {
            return;
        }
        if let Some(p) = self.profile_mut(id) {
            if let Some(level) = effects.status_return_level {
                p.status_return_level = level.min(2);
            }
            if let Some(delay) = effects.return_delay {
                p.return_delay = Some(delay);
            }
        }
        if let Some(new_id) = effects.new_id.filter(|&n| n <= MAX_DEVICE_ID && n != id) {
            let moved = self.profile(id);
            if let Some(p) = self.profile_mut(new_id) {
                *p = moved;
            }
            if let Some(p) = self.profile_mut(id) {
                *p = Profile::default();
            }
        }
    }

    /// Updates the record of `id` after an unanswered write of `data` at `address`.
    pub(super) fn note_write(&mut self, id: u8, address: u16, data: &[u8]) {
        let effects = self.write_effects(id, address, data);
        self.apply_effects(id, effects);
    }
}
