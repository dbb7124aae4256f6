//! `dyret decode`: read captured bus bytes from stdin, print JSON lines on stdout.

use std::io::{Read, Write};

use anyhow::Context;
use dyret::decode::{self, DecodeError, Protocol};

/// Arguments of `dyret decode`.
#[derive(clap::Args, Debug)]
pub struct DecodeArgs {
    /// Wire format of the input.
    #[arg(long, value_enum)]
    pub protocol: ProtocolArg,
    /// Read raw bytes instead of hex text.
    #[arg(long)]
    pub raw: bool,
}

/// `--protocol` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ProtocolArg {
    /// Dynamixel Protocol 2.0 (the servo bus and the actuator board).
    Dynamixel,
    /// Xbus (the Xsens MTi-30).
    Xbus,
}

/// Runs the command on stdin/stdout.
pub fn run(args: &DecodeArgs) -> anyhow::Result<()> {
    let mut input = Vec::new();
    std::io::stdin()
        .lock()
        .read_to_end(&mut input)
        .context("reading stdin")?;
    let protocol = match args.protocol {
        ProtocolArg::Dynamixel => Protocol::Dynamixel,
        ProtocolArg::Xbus => Protocol::Xbus,
    };
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    match decode::run(protocol, args.raw, &input, &mut out) {
        // `dyret decode | head` closing the pipe is not an error.
        Err(DecodeError::Io(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(e.into()),
        Ok(_) => out
            .flush()
            .or_else(|e| {
                if e.kind() == std::io::ErrorKind::BrokenPipe {
                    Ok(())
                } else {
                    Err(e)
                }
            })
            .context("writing stdout"),
    }
}
