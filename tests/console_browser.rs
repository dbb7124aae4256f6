//! The console end to end in a real browser: Debian's chromium, headless, driven over WebDriver
//! (chromedriver). A real `dyret daemon --sim` and a real `dyret console`; an 8-evaluation
//! experiment run by clicking the page's buttons only; the E-STOP button (the daemon sees the
//! request at tick n and turns torque off at n + 1; the click-to-torque-off time is printed);
//! the replay of an evaluation, played; screenshots of the live page and of the replay.
//!
//! Needs `chromium` and `chromium-driver` (`.ci/run` installs them). Without them the test says
//! so and passes, unless `DYRET_BROWSER_TEST=1` (as in CI), where it fails. With
//! `DYRET_CONSOLE_SCREENSHOTS=DIR` the screenshots are written there (docs/ holds the ones the
//! documentation shows).

#[path = "common/console_stack.rs"]
mod console_stack;

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use console_stack::{free_port, Stack};
use dyret::daemon::api::{Event, Request, RobotState};
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn browser_available() -> bool {
    let present = Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists();
    if !present {
        assert!(
            std::env::var("DYRET_BROWSER_TEST").as_deref() != Ok("1"),
            "DYRET_BROWSER_TEST=1 but {CHROMIUM} or {CHROMEDRIVER} is missing (apt-get install chromium chromium-driver)"
        );
        eprintln!(
            "skipped: no {CHROMIUM} / {CHROMEDRIVER} (apt-get install chromium chromium-driver)"
        );
    }
    present
}

/// Starts chromedriver on a free loopback port and waits (bounded) until it listens.
fn start_driver() -> (Driver, String) {
    let port = free_port();
    let child = Command::new(CHROMEDRIVER)
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start chromedriver");
    let driver = Driver(child);
    let end = Instant::now() + Duration::from_secs(30);
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < end, "chromedriver did not listen");
        std::thread::sleep(Duration::from_millis(20));
    }
    (driver, format!("http://127.0.0.1:{port}"))
}

async fn open_browser(webdriver: &str) -> Client {
    let caps = json!({
        "goog:chromeOptions": {
            "binary": CHROMIUM,
            "args": [
                "--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                "--window-size=1280,1900", "--no-proxy-server"
            ]
        }
    });
    let Value::Object(caps) = caps else {
        unreachable!()
    };
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(webdriver)
        .await
        .expect("a WebDriver session")
}

/// Evaluates `script` (a function body that returns JSON) in the page.
async fn page(c: &Client, script: &str) -> Value {
    c.execute(script, vec![]).await.expect("script")
}

/// Polls `probe` every 50 ms until it gives a value, at most `wall`.
async fn poll<T, F, Fut>(what: &str, wall: Duration, mut probe: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let end = Instant::now() + wall;
    loop {
        if let Some(v) = probe().await {
            return v;
        }
        assert!(Instant::now() < end, "waited {wall:?} for {what}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

const PAGE_STATE: &str = r#"
    const panel = document.getElementById('prompt-panel');
    const progress = document.getElementById('exp-progress');
    return {
        state: document.getElementById('state').dataset.state || null,
        prompt: panel.classList.contains('hidden') ? null : Number(panel.dataset.seq),
        evaluations: progress.dataset.evaluations ? Number(progress.dataset.evaluations) : null,
        ended: progress.dataset.ended || null,
        replay_frames: Number(document.getElementById('replay-status').dataset.frames || 0),
        replay_status: document.getElementById('replay-status').textContent,
        replay_time: document.getElementById('replay-time').textContent,
        replay_buttons: document.querySelectorAll('button.replay').length,
    };
"#;

fn screenshot_dir(stack: &Stack) -> PathBuf {
    std::env::var_os("DYRET_CONSOLE_SCREENSHOTS")
        .map_or_else(|| stack.dir.path().to_path_buf(), PathBuf::from)
}

fn save_png(dir: &Path, name: &str, png: &[u8]) {
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{name} is not a PNG");
    std::fs::write(dir.join(name), png).expect("write the screenshot");
    eprintln!(
        "screenshot {} ({} bytes)",
        dir.join(name).display(),
        png.len()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_experiment_by_clicking_the_estop_and_a_replay_in_chromium() {
    if !browser_available() {
        return;
    }
    let stack = tokio::task::spawn_blocking(|| Stack::start("max"))
        .await
        .expect("stack");
    let (_driver, webdriver) = start_driver();
    let c = open_browser(&webdriver).await;
    let url = format!("http://{}/", stack.addr);
    c.goto(&url).await.expect("open the console");
    poll("the live status", Duration::from_secs(60), || async {
        let s = page(&c, PAGE_STATE).await;
        (s["state"] == "resting").then_some(())
    })
    .await;

    // Start an 8-evaluation experiment from the form.
    let evaluations = c.find(Locator::Id("exp-evaluations")).await.expect("form");
    evaluations.clear().await.expect("clear");
    evaluations.send_keys("8").await.expect("type");
    c.find(Locator::Id("exp-start"))
        .await
        .expect("start")
        .click()
        .await
        .expect("click");

    // Answer every prompt with the Continue button until the experiment finishes.
    let mut answered = 0u64;
    let mut last_seq = 0u64;
    let finished_at = Instant::now() + Duration::from_secs(600);
    loop {
        let s = page(&c, PAGE_STATE).await;
        if s["ended"] == "finished" {
            break;
        }
        assert!(
            Instant::now() < finished_at,
            "the experiment did not finish: {s}"
        );
        match s["prompt"].as_u64() {
            Some(seq) if seq > last_seq => {
                if answered == 9 {
                    // The live page at a prompt, mid-experiment, for the documentation.
                    let shot = c.screenshot().await.expect("screenshot");
                    save_png(&screenshot_dir(&stack), "console-live.png", &shot);
                }
                // The page may redraw the prompt between finding and clicking (a status push):
                // then look again.
                let clicked = match c
                    .find(Locator::Css(
                        r#"#prompt-actions button[data-action="continue"]"#,
                    ))
                    .await
                {
                    Ok(button) => button.click().await.is_ok(),
                    Err(_) => false,
                };
                if clicked {
                    last_seq = seq;
                    answered += 1;
                }
            }
            _ => tokio::time::sleep(Duration::from_millis(50)).await,
        }
    }
    // Every evaluation needs a reset and a keep: at least 16 clicks.
    assert!(answered >= 16, "{answered} prompts answered");
    let view = {
        let mut client = stack.client();
        match client.request(Request::Experiment {
            id: "sim-daemon-c0-e8-s1".into(),
        }) {
            Ok(dyret::daemon::api::Response::Experiment(v)) => v,
            other => panic!("experiment: {other:?}"),
        }
    };
    assert_eq!(view.evaluations, 8);
    let journal = std::fs::read_to_string(view.dir.join("journal.jsonl")).expect("journal");
    assert!(
        journal.contains(r#""origin":"console client-"#)
            && journal.contains(r#""reset_by":"console client-"#),
        "the journal does not say the console answered"
    );
    let shots = screenshot_dir(&stack);
    poll(
        "the history's replay buttons",
        Duration::from_secs(30),
        || async {
            (page(&c, PAGE_STATE).await["replay_buttons"].as_u64() >= Some(8)).then_some(())
        },
    )
    .await;

    // E-STOP: the daemon sees the request at tick n and torque is off at n + 1.
    let mut events = stack.client();
    events.request(Request::Subscribe).expect("subscribe");
    let estop = c
        .find(Locator::Id("estop"))
        .await
        .expect("the E-STOP button");
    let clicked = Instant::now();
    estop.click().await.expect("click E-STOP");
    let (requested, effective, latency) = loop {
        match events.next_event(Duration::from_secs(10)).expect("events") {
            Some(Event::Estop {
                requested_tick,
                effective_tick,
                ..
            }) => {
                break (requested_tick, effective_tick, clicked.elapsed());
            }
            Some(_) => {}
            None => panic!("no e-stop event within 10 s of the click"),
        }
    };
    assert_eq!(
        effective,
        requested + 1,
        "torque off at the tick after the request"
    );
    let status = stack.status();
    assert_eq!(status.state, RobotState::Estopped);
    assert!(status.servos.iter().all(|s| !s.torque_on));
    eprintln!(
        "e-stop: click to torque off {:.1} ms (request seen at tick {requested}, torque off at tick {effective})",
        latency.as_secs_f64() * 1e3
    );
    poll(
        "the page showing the e-stop",
        Duration::from_secs(10),
        || async { (page(&c, PAGE_STATE).await["state"] == "estopped").then_some(()) },
    )
    .await;
    let in_page = page(
        &c,
        "return Number(document.getElementById('estop').dataset.answeredMs);",
    )
    .await;
    eprintln!("e-stop: in the page, click to the daemon's answer (torque off) {in_page} ms");

    // Replay the first kept evaluation and play it.
    let replay_button = c
        .find(Locator::Css("button.replay"))
        .await
        .expect("a Replay button");
    replay_button.click().await.expect("click Replay");
    let frames = poll("the replay's frames", Duration::from_secs(30), || async {
        let s = page(&c, PAGE_STATE).await;
        s["replay_frames"].as_u64().filter(|n| *n > 0)
    })
    .await;
    let s = page(&c, PAGE_STATE).await;
    assert!(
        !s["replay_status"]
            .as_str()
            .unwrap_or_default()
            .contains("unavailable"),
        "{s}"
    );
    assert!(
        frames >= 500,
        "{frames} frames for a 10 s walk sampled at 100 Hz"
    );
    c.find(Locator::Id("replay-play"))
        .await
        .expect("play")
        .click()
        .await
        .expect("click Play");
    poll("the replay to advance", Duration::from_secs(30), || async {
        let t = page(&c, PAGE_STATE).await["replay_time"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        t.trim_end_matches(" s")
            .parse::<f64>()
            .ok()
            .filter(|t| *t >= 3.0)
    })
    .await;
    let panel = c
        .find(Locator::Id("replay-panel"))
        .await
        .expect("replay panel");
    save_png(
        &shots,
        "console-replay.png",
        &panel.screenshot().await.expect("screenshot"),
    );
    c.close().await.expect("close the browser");
}
