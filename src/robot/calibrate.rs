//! The operator flow of `dyret calibrate`: record every joint's zero offset with torque off.
//!
//! The flow talks to the servos through [`JointReader`] (torque off, read raw positions) and to the
//! operator through any `BufRead` / `Write` pair, so it runs the same on a terminal and in tests with
//! a scripted reader and scripted input. Only the zero offsets change: IDs, models, directions,
//! limits and geometry are kept from the base calibration (the existing file, or the nominal one).
//!
//! Steps: warn and confirm → torque off all servos → "place every joint at its zero pose, press
//! Enter" → read the positions several times (median; a joint that moved while being read is
//! flagged) → show old and new offsets → check that the limits still fit the encoder → confirm →
//! write atomically (temporary file + rename), keeping a timestamped backup of the old file.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use super::calibration::{Calibration, CalibrationError, Ticks};
use super::{Joint, JOINT_COUNT};

/// How many times the positions are read; the median is recorded.
pub const SAMPLES: usize = 5;

/// Spread (max − min) of one joint's samples above which the joint is reported as moving, ticks.
pub const MAX_SPREAD_TICKS: i32 = 4;

/// An offset change larger than this (about 17°) is pointed out before writing, ticks.
pub const LARGE_CHANGE_TICKS: i32 = 200;

/// The servo access the flow needs; the daemon's Dynamixel client implements it on the real bus.
pub trait JointReader {
    /// The reader's error (bus or transport failure).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Turns torque off on every servo (Torque Enable = 0, broadcast or one by one).
    ///
    /// # Errors
    /// A bus failure.
    fn torque_off_all(&mut self) -> Result<(), Self::Error>;

    /// Reads Present Position of the servos `ids` (joint order); `None` for a servo that did not
    /// answer.
    ///
    /// # Errors
    /// A bus failure that lost every reply.
    fn read_positions(
        &mut self,
        ids: &[u8; JOINT_COUNT],
    ) -> Result<[Option<Ticks>; JOINT_COUNT], Self::Error>;
}

/// How the flow ended without an error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// The file was written.
    Written {
        /// The calibration file.
        path: PathBuf,
        /// The copy of the previous file, if there was one.
        backup: Option<PathBuf>,
    },
    /// The operator quit (or input ended); nothing was written.
    Aborted,
}

/// Why the flow failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// The servos could not be reached.
    #[error("servo bus: {0}")]
    Reader(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// The terminal could not be read or written.
    #[error("terminal: {0}")]
    Terminal(#[from] std::io::Error),
    /// The calibration file could not be written.
    #[error(transparent)]
    Save(#[from] CalibrationError),
}

/// The operator's answer to a prompt.
enum Answer {
    Yes,
    Retry,
    Quit,
}

/// Prints `prompt` and reads one line; end of input is [`Answer::Quit`].
fn ask<R: BufRead, W: Write>(
    input: &mut R,
    out: &mut W,
    prompt: &str,
) -> std::io::Result<Option<String>> {
    write!(out, "{prompt}")?;
    out.flush()?;
    let mut line = String::new();
    if input.read_line(&mut line)? == 0 {
        writeln!(out)?;
        return Ok(None);
    }
    Ok(Some(line.trim().to_lowercase()))
}

/// Asks until the answer is one of yes / retry / quit.
fn choose<R: BufRead, W: Write>(
    input: &mut R,
    out: &mut W,
    prompt: &str,
) -> std::io::Result<Answer> {
    loop {
        match ask(input, out, prompt)?.as_deref() {
            None | Some("q" | "quit") => return Ok(Answer::Quit),
            Some("y" | "yes") => return Ok(Answer::Yes),
            Some("r" | "retry") => return Ok(Answer::Retry),
            Some(_) => writeln!(out, "Please answer y, r or q.")?,
        }
    }
}

/// The median of each joint over the samples, and the joints that moved or did not answer.
struct Reading {
    zero: [Ticks; JOINT_COUNT],
    missing: Vec<Joint>,
    moving: Vec<(Joint, i32)>,
}

fn read_zero<J: JointReader>(
    reader: &mut J,
    ids: &[u8; JOINT_COUNT],
) -> Result<Reading, CalibrateError> {
    let mut samples: [Vec<i32>; JOINT_COUNT] = std::array::from_fn(|_| Vec::with_capacity(SAMPLES));
    for _ in 0..SAMPLES {
        let positions = reader
            .read_positions(ids)
            .map_err(|e| CalibrateError::Reader(Box::new(e)))?;
        for (s, p) in samples.iter_mut().zip(positions) {
            if let Some(Ticks(t)) = p {
                s.push(t);
            }
        }
    }
    let mut reading = Reading {
        zero: [Ticks(0); JOINT_COUNT],
        missing: Vec::new(),
        moving: Vec::new(),
    };
    for (i, s) in samples.iter_mut().enumerate() {
        let joint = Joint::ALL[i];
        // A joint must answer every read: a flaky servo is not a trustworthy zero.
        if s.len() < SAMPLES {
            reading.missing.push(joint);
            continue;
        }
        s.sort_unstable();
        reading.zero[i] = Ticks(s[s.len() / 2]);
        let spread = s[s.len() - 1] - s[0];
        if spread > MAX_SPREAD_TICKS {
            reading.moving.push((joint, spread));
        }
    }
    Ok(reading)
}

/// Runs the flow: records new zero offsets into a copy of `base` and writes it to `path`.
///
/// # Errors
/// [`CalibrateError`] for a bus, terminal or file failure; quitting is [`Outcome::Aborted`].
pub fn run<J: JointReader, R: BufRead, W: Write>(
    reader: &mut J,
    base: &Calibration,
    path: &Path,
    input: &mut R,
    out: &mut W,
) -> Result<Outcome, CalibrateError> {
    let ids = base.servo_ids();
    writeln!(
        out,
        "dyret calibrate: recording the zero offsets of the 12 joints into {}.",
        path.display()
    )?;
    writeln!(
        out,
        "Torque will be turned OFF on every servo: support the robot so that it cannot fall."
    )?;
    match choose(input, out, "Turn torque off now? [y]es / [q]uit: ")? {
        Answer::Yes => {}
        Answer::Retry | Answer::Quit => return Ok(aborted(out)?),
    }
    reader
        .torque_off_all()
        .map_err(|e| CalibrateError::Reader(Box::new(e)))?;
    writeln!(out, "Torque is off.")?;
    loop {
        writeln!(
            out,
            "Place every joint at its zero pose (each leg straight down, coxa and knee straight; see calibration/README.md)."
        )?;
        if ask(
            input,
            out,
            "Press Enter when every joint is in place (q to quit): ",
        )?
        .is_none_or(|a| a == "q" || a == "quit")
        {
            return Ok(aborted(out)?);
        }
        let reading = read_zero(reader, &ids)?;
        if !reading.missing.is_empty() {
            let names: Vec<String> = reading
                .missing
                .iter()
                .map(|&j| format!("{j} (ID {})", ids[j.index()]))
                .collect();
            writeln!(
                out,
                "No reply from: {}. Check the cables and power.",
                names.join(", ")
            )?;
            match choose(input, out, "[r]etry / [q]uit: ")? {
                Answer::Retry | Answer::Yes => continue,
                Answer::Quit => return Ok(aborted(out)?),
            }
        }
        show_table(out, base, &reading)?;
        for (joint, spread) in &reading.moving {
            writeln!(
                out,
                "Warning: {joint} moved by {spread} ticks while being read; hold it still."
            )?;
        }
        let candidate = match base.with_zero_offsets(reading.zero) {
            Ok(c) => c,
            Err(problems) => {
                writeln!(out, "These offsets do not fit the calibrated limits:")?;
                for p in &problems {
                    writeln!(out, "  {}: {}", p.field, p.message)?;
                }
                writeln!(
                    out,
                    "Check the zero pose (or widen the limits in the file by hand)."
                )?;
                match choose(input, out, "[r]etry / [q]uit: ")? {
                    Answer::Retry | Answer::Yes => continue,
                    Answer::Quit => return Ok(aborted(out)?),
                }
            }
        };
        match choose(
            input,
            out,
            &format!(
                "Write these offsets to {}? [y]es / [r]e-read / [q]uit: ",
                path.display()
            ),
        )? {
            Answer::Yes => {
                let backup = candidate.save(path)?;
                writeln!(out, "Wrote {}.", path.display())?;
                if let Some(b) = &backup {
                    writeln!(out, "The previous file is kept as {}.", b.display())?;
                }
                return Ok(Outcome::Written {
                    path: path.to_owned(),
                    backup,
                });
            }
            Answer::Retry => continue,
            Answer::Quit => return Ok(aborted(out)?),
        }
    }
}

fn aborted<W: Write>(out: &mut W) -> std::io::Result<Outcome> {
    writeln!(out, "Aborted; nothing was written.")?;
    Ok(Outcome::Aborted)
}

fn show_table<W: Write>(out: &mut W, base: &Calibration, reading: &Reading) -> std::io::Result<()> {
    writeln!(
        out,
        "{:<10} {:>3} {:>6} {:>6} {:>7}",
        "joint", "ID", "old", "new", "change"
    )?;
    for (i, joint) in Joint::ALL.iter().enumerate() {
        let j = base.joint(*joint);
        let new = reading.zero[i].0;
        let change = new - j.zero_offset_ticks;
        let flag = if change.abs() > LARGE_CHANGE_TICKS {
            "  <- large change"
        } else {
            ""
        };
        writeln!(
            out,
            "{:<10} {:>3} {:>6} {:>6} {:>+7}{flag}",
            joint.name(),
            j.id,
            j.zero_offset_ticks,
            new,
            change
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;
    use std::io::Cursor;

    #[derive(Debug, thiserror::Error)]
    #[error("scripted bus failure")]
    struct BusDown;

    /// A reader that plays back scripted position reads.
    struct Scripted {
        torque_off: bool,
        reads: VecDeque<[Option<Ticks>; JOINT_COUNT]>,
        fail: bool,
    }

    impl Scripted {
        fn new(reads: Vec<[Option<Ticks>; JOINT_COUNT]>) -> Self {
            Self {
                torque_off: false,
                reads: reads.into(),
                fail: false,
            }
        }
    }

    impl JointReader for Scripted {
        type Error = BusDown;
        fn torque_off_all(&mut self) -> Result<(), BusDown> {
            if self.fail {
                return Err(BusDown);
            }
            self.torque_off = true;
            Ok(())
        }
        fn read_positions(
            &mut self,
            ids: &[u8; JOINT_COUNT],
        ) -> Result<[Option<Ticks>; JOINT_COUNT], BusDown> {
            assert!(self.torque_off, "positions read before torque off");
            assert_eq!(*ids, std::array::from_fn(|i| i as u8));
            self.reads.pop_front().ok_or(BusDown)
        }
    }

    fn all(t: i32) -> [Option<Ticks>; JOINT_COUNT] {
        std::array::from_fn(|i| Some(Ticks(t + i as i32)))
    }

    fn run_script(
        reader: &mut Scripted,
        stdin: &str,
        path: &Path,
    ) -> (Result<Outcome, CalibrateError>, String) {
        let mut out = Vec::new();
        let result = run(
            reader,
            &Calibration::nominal(),
            path,
            &mut Cursor::new(stdin.as_bytes()),
            &mut out,
        );
        (result, String::from_utf8(out).expect("utf-8"))
    }

    #[test]
    fn records_the_median_and_writes_with_a_backup() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("dyret.json");
        Calibration::nominal().save(&path).expect("old file");
        // Five reads; the median of 2000, 2001, 2002, 2001, 2000 is 2001 (+ the joint index).
        let reads = [2000, 2001, 2002, 2001, 2000].map(all).to_vec();
        let mut reader = Scripted::new(reads);
        let (result, out) = run_script(&mut reader, "y\n\ny\n", &path);
        let outcome = result.expect("flow runs");
        let Outcome::Written {
            backup: Some(backup),
            ..
        } = outcome
        else {
            panic!("expected a write with a backup: {outcome:?}\n{out}");
        };
        let written = Calibration::load(&path).expect("valid file");
        for joint in Joint::ALL {
            assert_eq!(
                written.joint(joint).zero_offset_ticks,
                2001 + joint.index() as i32
            );
        }
        assert_eq!(
            Calibration::load(&backup).expect("backup"),
            Calibration::nominal()
        );
        assert!(out.contains("Torque will be turned OFF"), "{out}");
        assert!(out.contains("zero pose"), "{out}");
        assert!(
            out.contains("fl_coxa      0   2048   2001     -47"),
            "{out}"
        );
        assert!(out.contains("Wrote"), "{out}");
    }

    #[test]
    fn quitting_or_end_of_input_writes_nothing() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("dyret.json");
        for stdin in ["q\n", "", "y\nq\n", "y\n\nq\n", "y\n\n"] {
            let mut reader = Scripted::new([2048; 5].map(all).to_vec());
            let (result, out) = run_script(&mut reader, stdin, &path);
            assert_eq!(
                result.expect("no error"),
                Outcome::Aborted,
                "{stdin:?}: {out}"
            );
            assert!(!path.exists(), "{stdin:?}");
            assert!(out.contains("nothing was written"), "{out}");
        }
        // Torque stays on if the operator quits at the first prompt.
        let mut reader = Scripted::new(Vec::new());
        let _ = run_script(&mut reader, "q\n", &path);
        assert!(!reader.torque_off);
    }

    #[test]
    fn silent_servos_are_named_and_can_be_retried() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("dyret.json");
        let mut flaky = all(2048);
        flaky[4] = None;
        let mut reads = vec![all(2048), flaky, all(2048), all(2048), all(2048)];
        reads.extend([2050; 5].map(all));
        let mut reader = Scripted::new(reads);
        let (result, out) = run_script(&mut reader, "y\n\nr\n\ny\n", &path);
        assert!(
            matches!(result.expect("runs"), Outcome::Written { backup: None, .. }),
            "{out}"
        );
        assert!(out.contains("No reply from: fr_femur (ID 4)"), "{out}");
        assert_eq!(
            Calibration::load(&path)
                .unwrap()
                .joint(Joint::ALL[0])
                .zero_offset_ticks,
            2050
        );
    }

    #[test]
    fn moving_joints_and_large_changes_are_pointed_out() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("dyret.json");
        let mut reads = [2048; 5].map(all).to_vec();
        reads[4][2] = Some(Ticks(2100));
        reads[3][2] = Some(Ticks(2100));
        reads[2][2] = Some(Ticks(2100));
        let mut reader = Scripted::new(reads);
        let (result, out) = run_script(&mut reader, "y\n\nq\n", &path);
        assert_eq!(result.expect("runs"), Outcome::Aborted);
        assert!(out.contains("fl_tibia moved by 50 ticks"), "{out}");
        let mut reader = Scripted::new([2400; 5].map(all).to_vec());
        let (_, out) = run_script(&mut reader, "y\n\nq\n", &path);
        assert!(out.contains("<- large change"), "{out}");
    }

    #[test]
    fn offsets_that_push_the_limits_off_the_encoder_are_refused() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("dyret.json");
        let mut reads = [100; 5].map(all).to_vec();
        reads.extend([2048; 5].map(all));
        let mut reader = Scripted::new(reads);
        // First reading refused (limits ±1.57 rad around 100 ticks leave the encoder), retry, write.
        let (result, out) = run_script(&mut reader, "y\n\nr\n\ny\n", &path);
        assert!(
            matches!(result.expect("runs"), Outcome::Written { .. }),
            "{out}"
        );
        assert!(out.contains("do not fit the calibrated limits"), "{out}");
        assert!(out.contains("joints[0].limits_rad.lower"), "{out}");
    }

    #[test]
    fn bus_failures_are_errors() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("dyret.json");
        let mut reader = Scripted::new(Vec::new());
        reader.fail = true;
        let (result, _) = run_script(&mut reader, "y\n", &path);
        assert!(matches!(result, Err(CalibrateError::Reader(_))));
        let mut reader = Scripted::new(vec![all(2048)]);
        let (result, _) = run_script(&mut reader, "y\n\n", &path);
        assert!(result
            .expect_err("ran out of reads")
            .to_string()
            .contains("scripted bus failure"));
        assert!(!path.exists());
    }

    #[test]
    fn unclear_answers_are_asked_again() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("dyret.json");
        let mut reader = Scripted::new([2048; 5].map(all).to_vec());
        let (result, out) = run_script(&mut reader, "maybe\nYES\n\nsure\ny\n", &path);
        assert!(
            matches!(result.expect("runs"), Outcome::Written { .. }),
            "{out}"
        );
        assert_eq!(out.matches("Please answer y, r or q.").count(), 2, "{out}");
    }
}
