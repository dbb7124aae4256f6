//! The daemon's control loop on the simulated robot in real time (sim-speed 1 unless told):
//! prints the achieved rate, jitter p50/p99/max, overruns and busy time.
//!
//! `cargo run --release --example loop_bench -- --rate 200 --seconds 10 [--walk] [--speed X]`

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use dyret::config::DaemonConfig;
use dyret::daemon::api::{Request, Response, Service};
use dyret::daemon::control_loop::SimSpeed;
use dyret::daemon::Daemon;
use dyret::robot::Calibration;

fn main() -> anyhow::Result<()> {
    let mut rate = 100u32;
    let mut seconds = 10.0f64;
    let mut walk = false;
    let mut speed = SimSpeed::Times(1.0);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--rate" => rate = args.next().unwrap_or_default().parse()?,
            "--seconds" => seconds = args.next().unwrap_or_default().parse()?,
            "--walk" => walk = true,
            "--speed" => {
                speed = args
                    .next()
                    .unwrap_or_default()
                    .parse()
                    .map_err(|e: String| anyhow::anyhow!(e))?
            }
            other => anyhow::bail!("unknown argument {other}"),
        }
    }
    let mut config = DaemonConfig::default();
    config.control.loop_rate_hz = rate;
    let d = Daemon::start_sim(
        config,
        Calibration::nominal(),
        speed,
        Arc::new(AtomicBool::new(false)),
    )?;
    let service = d.service();
    let status = || match service.handle(Request::Status) {
        Ok(Response::Status(s)) => Ok(*s),
        other => Err(anyhow::anyhow!("{other:?}")),
    };
    let t0 = status()?.timing.ticks;
    let wall = Instant::now();
    if walk {
        service
            .handle(Request::Walk {
                complexity: 0.0,
                genotype: None,
                duration_s: seconds + 5.0,
            })
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let s = status()?;
    let elapsed = wall.elapsed().as_secs_f64();
    let t = &s.timing;
    println!(
        "rate {rate} Hz, {seconds} s, walk {walk}: achieved {:.2} Hz (wall), period mean {:.3} ms, \
         jitter p50 {:.0} µs p99 {:.0} µs max {:.0} µs, overruns {} of {} ticks, busy mean {:.0} µs",
        (t.ticks - t0) as f64 / elapsed,
        t.period_mean_ms,
        t.jitter_p50_us,
        t.jitter_p99_us,
        t.jitter_max_us,
        t.overruns,
        t.ticks,
        t.busy_mean_us
    );
    d.shutdown();
    Ok(())
}
