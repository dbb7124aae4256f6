//! `dyret scan`: find every device on a Dynamixel bus and show what it is and its present state.

use std::io::Write;
use std::time::Duration;

use anyhow::Context;
use dyret::actuators::ActuatorBoard;
use dyret::dynamixel::{
    BusConfig, BusError, DeviceModel, DynamixelBus, PingInfo, RetryPolicy, MAX_DEVICE_ID,
};
use dyret::transport::serial::SerialTransport;
use dyret::transport::Transport;
use dyret_firmware_protocol::control_table::{mx, units};
use serde::Serialize;

/// Arguments of `dyret scan`.
#[derive(clap::Args, Debug)]
pub struct ScanArgs {
    /// Serial device of the bus (e.g. /dev/ttyUSB0, or the servo_bus path `dyret sim --pty` prints).
    #[arg(long)]
    pub port: String,
    /// Line rate, bit/s.
    #[arg(long, default_value_t = 1_000_000)]
    pub baud: u32,
    /// One JSON object per device on stdout instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Host-side margin added to every reply deadline, ms (USB adapter latency, scheduling).
    #[arg(long, default_value_t = 2.0)]
    pub usb_margin_ms: f64,
    /// Skip the broadcast ping and ping IDs 0–252 one by one.
    #[arg(long)]
    pub no_broadcast: bool,
}

/// Present state of an MX servo.
#[derive(Debug, Serialize)]
struct ServoState {
    /// Present Position, ticks.
    position_ticks: i64,
    /// Present Position in the robot's convention (2048 ticks = 0 rad), rad.
    position_rad: f64,
    velocity_rad_s: f64,
    current_ma: f64,
    temperature_c: f64,
    voltage_v: f64,
    torque_enabled: bool,
    hardware_error: u8,
}

/// Present state of the actuator board.
#[derive(Debug, Serialize)]
struct BoardReport {
    lengths_mm: [f64; 8],
    states: Vec<&'static str>,
    homed: Vec<&'static str>,
    hardware_error: u8,
    voltage_v: f64,
    temperature_c: f64,
}

/// One line of the report.
#[derive(Debug, Serialize)]
struct DeviceReport {
    id: u8,
    model: &'static str,
    model_number: u16,
    firmware: u8,
    alert: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    return_delay_us: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    status_return_level: Option<u8>,
    #[serde(skip_serializing_if = "Option::is_none")]
    servo: Option<ServoState>,
    #[serde(skip_serializing_if = "Option::is_none")]
    board: Option<BoardReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// Runs the command.
pub fn run(args: &ScanArgs) -> anyhow::Result<()> {
    if !(args.usb_margin_ms.is_finite() && args.usb_margin_ms >= 0.0) {
        anyhow::bail!("--usb-margin-ms must be a non-negative number");
    }
    let port = SerialTransport::open(&args.port, args.baud)?;
    let config = BusConfig {
        usb_margin: Duration::from_secs_f64(args.usb_margin_ms / 1000.0),
        ..BusConfig::default()
    };
    let mut bus = DynamixelBus::new(port, config);
    let found = find_devices(&mut bus, args.no_broadcast).context("scanning the bus")?;
    if found.is_empty() {
        anyhow::bail!("no device answered on {} at {} bit/s", args.port, args.baud);
    }
    let mut out = std::io::stdout().lock();
    let written = (|| -> std::io::Result<()> {
        if !args.json {
            writeln!(out, "{:>3}  {:<14} {:>4}  state", "ID", "model", "fw")?;
        }
        for (id, info) in found {
            let report = describe(&mut bus, id, info).map_err(std::io::Error::other)?;
            if args.json {
                writeln!(out, "{}", serde_json::to_string(&report)?)?;
            } else {
                writeln!(out, "{}", table_line(&report))?;
            }
            out.flush()?;
        }
        Ok(())
    })();
    match written {
        // `dyret scan | head` closing the pipe is not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other.context("scan"),
    }
}

/// Broadcast ping; if nothing answers (or asked to), ping every ID.
fn find_devices<T: Transport>(
    bus: &mut DynamixelBus<T>,
    no_broadcast: bool,
) -> Result<Vec<(u8, PingInfo)>, BusError> {
    if !no_broadcast {
        let found = bus.broadcast_ping()?;
        if !found.is_empty() {
            return Ok(found);
        }
    }
    let retry = bus.config().retry;
    bus.config_mut().retry = RetryPolicy { ping: 0, ..retry };
    let mut found = Vec::new();
    for id in 0..=MAX_DEVICE_ID {
        match bus.ping(id) {
            Ok(info) => found.push((id, info)),
            Err(BusError::Transport(e)) => return Err(BusError::Transport(e)),
            Err(_) => {}
        }
    }
    bus.config_mut().retry = retry;
    Ok(found)
}

fn describe<T: Transport>(
    bus: &mut DynamixelBus<T>,
    id: u8,
    info: PingInfo,
) -> anyhow::Result<DeviceReport> {
    let model = info.model();
    let mut report = DeviceReport {
        id,
        model: model.name(),
        model_number: info.model_number,
        firmware: info.firmware_version,
        alert: info.alert,
        return_delay_us: None,
        status_return_level: None,
        servo: None,
        board: None,
        error: None,
    };
    if matches!(model, DeviceModel::Unknown(_)) {
        return Ok(report);
    }
    let result = (|| -> Result<(), anyhow::Error> {
        bus.learn_timing(id)?;
        report.return_delay_us = bus.return_delay(id).map(|d| d.as_micros() as u64);
        report.status_return_level = Some(bus.status_return_level(id));
        if model.is_mx() {
            report.servo = Some(servo_state(bus, id)?);
        } else {
            let board = ActuatorBoard::new(id);
            let s = board.read_status(bus)?;
            report.board = Some(BoardReport {
                lengths_mm: s.length_mm,
                states: s
                    .state
                    .iter()
                    .map(|st| st.map_or("undefined", |st| st.name()))
                    .collect(),
                homed: s.homed.iter().map(|c| c.name()).collect(),
                hardware_error: s.hardware_error,
                voltage_v: s.input_voltage_v,
                temperature_c: s.temperature_c,
            });
        }
        Ok(())
    })();
    if let Err(e) = result {
        if let Some(BusError::Transport(_)) = e.downcast_ref::<BusError>() {
            return Err(e);
        }
        report.error = Some(format!("{e:#}"));
    }
    Ok(report)
}

/// The MX state block plus Torque Enable and Hardware Error Status; an alert is reported, not fatal.
fn servo_state<T: Transport>(bus: &mut DynamixelBus<T>, id: u8) -> Result<ServoState, BusError> {
    let block = bus
        .read_reply(id, mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN)?
        .data
        .to_vec();
    let field = |f: &dyret_firmware_protocol::control_table::Field| -> i64 {
        f.decode_in(mx::STATE_BLOCK_ADDRESS, &block).unwrap_or(0)
    };
    let position_ticks = field(&mx::PRESENT_POSITION);
    let velocity = field(&mx::PRESENT_VELOCITY);
    let current = field(&mx::PRESENT_CURRENT);
    let voltage = field(&mx::PRESENT_INPUT_VOLTAGE);
    let temperature = field(&mx::PRESENT_TEMPERATURE);
    let torque = bus
        .read_reply(id, mx::TORQUE_ENABLE.address, 1)?
        .data
        .first()
        == Some(&1);
    let hardware_error = bus
        .read_reply(id, mx::HARDWARE_ERROR_STATUS.address, 1)?
        .data
        .first()
        .copied()
        .unwrap_or(0);
    let clamp_i32 = |v: i64| i32::try_from(v).unwrap_or(if v < 0 { i32::MIN } else { i32::MAX });
    Ok(ServoState {
        position_ticks,
        position_rad: units::ticks_to_rad(clamp_i32(position_ticks.saturating_sub(2048))),
        velocity_rad_s: units::velocity_raw_to_rad_per_s(clamp_i32(velocity)),
        current_ma: units::current_raw_to_ma(i16::try_from(current).unwrap_or(0)),
        temperature_c: units::temperature_raw_to_c(u8::try_from(temperature).unwrap_or(0)),
        voltage_v: units::voltage_raw_to_v(u16::try_from(voltage).unwrap_or(0)),
        torque_enabled: torque,
        hardware_error,
    })
}

fn table_line(r: &DeviceReport) -> String {
    let state = if let Some(s) = &r.servo {
        format!(
            "position {:+.3} rad ({} ticks), {:.0} °C, {:.1} V, torque {}, hardware error 0x{:02X}",
            s.position_rad,
            s.position_ticks,
            s.temperature_c,
            s.voltage_v,
            if s.torque_enabled { "on" } else { "off" },
            s.hardware_error
        )
    } else if let Some(b) = &r.board {
        let lengths: Vec<String> = b.lengths_mm.iter().map(|l| format!("{l:.2}")).collect();
        format!(
            "lengths mm [{}], states [{}], homed {}, {:.0} °C, {:.1} V, hardware error 0x{:02X}",
            lengths.join(" "),
            b.states.join(" "),
            b.homed.len(),
            b.temperature_c,
            b.voltage_v,
            b.hardware_error
        )
    } else {
        String::new()
    };
    let state = match &r.error {
        Some(e) if state.is_empty() => format!("error: {e}"),
        Some(e) => format!("{state}; error: {e}"),
        None => state,
    };
    format!(
        "{:>3}  {:<14} {:>4}  {}{}",
        r.id,
        r.model,
        r.firmware,
        if r.alert { "ALERT " } else { "" },
        state
    )
}
