//! `dyret evolve`, `dyret experiments`, `dyret experiment show`: run (or resume) an experiment,
//! list experiments, show one.
//!
//! With `--sim` the experiment runs in this process on the simulated robot (`evolve_sim`; not in
//! a robot build). The journal is written with `Durability::ProcessCrash` (an fsync per line
//! would cost more than an evaluation); a killed run resumes all the same when the command is
//! run again with the same arguments; Ctrl-C stops it cleanly at the next evaluation.
//!
//! With `--socket SOCKET` (the default without `--sim`) the experiment is submitted to the daemon,
//! which runs it on its robot; this command subscribes to the daemon's events, walks the operator
//! through every prompt (reset the robot, keep or retry a result, enter the distance walked…)
//! with a progress bar, and prints the same result as `--sim` when the experiment ends. Stopping
//! the command leaves the experiment waiting in the daemon; the same command follows it again.

use std::io::{BufRead, IsTerminal as _, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use dyret::config::DaemonConfig;
use dyret::daemon::api::{ErrorKind, Event, Prompt, PromptKind, Request, Response};
use dyret::daemon::client::{Client, ClientError, ConnectProblem};
use dyret::evolution::PAPER_REFERENCE;
use dyret::supervisor::{
    list_experiments, show_experiment, ExperimentConfig, ExperimentView, OperatorAction,
    PositionSource, Status, Summary, SummaryMember,
};

use super::values::plural;

/// Arguments of `dyret evolve`.
#[derive(clap::Args, Debug)]
pub struct EvolveArgs {
    /// Gait complexity: a fraction in [0, 1], i.e. 0–100 % (paper §3.2).
    #[arg(
        long,
        value_parser = super::values::complexity,
        required_unless_present = "complexity_schedule",
        conflicts_with = "complexity_schedule"
    )]
    pub complexity: Option<f64>,
    /// A complexity that grows during the run, `EVALUATIONS:COMPLEXITY,…` starting at 0 (e.g.
    /// `0:0.1,512:0.3,2048:0.6`): at each switch every parameter's range widens to the new
    /// complexity's (each gait is kept) and the population grows to its size. Complexities
    /// never decrease; each switch point must end a generation.
    #[arg(long, value_name = "SCHEDULE", value_parser = super::values::complexity_schedule)]
    pub complexity_schedule: Option<super::values::ScheduleArg>,
    /// Evaluation budget (it must end a generation: a multiple of the population, or with a
    /// schedule of the last stage's population from its switch point).
    #[arg(long)]
    pub evaluations: u64,
    /// Population size (default: the paper's for the complexity).
    #[arg(long)]
    pub population: Option<usize>,
    /// Seed of the evolution.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Evolve the femur and tibia lengths too.
    #[arg(long)]
    pub morphology: bool,
    /// State directory holding the experiment directories (with --sim; the daemon keeps its
    /// own, `paths.state_dir`).
    #[arg(
        long = "state-dir",
        visible_alias = "out",
        value_name = "DIR",
        default_value = "experiments"
    )]
    pub out: PathBuf,
    /// Experiment id (default: from the settings, e.g. `sim-c0.2-e64-s1`; the same arguments
    /// resume the same experiment).
    #[arg(long)]
    pub id: Option<String>,
    /// Run on the simulated robot in this process (no daemon needed).
    #[arg(long)]
    pub sim: bool,
    /// Submit the experiment to the daemon at this control socket (the default without --sim:
    /// /run/dyret/dyret.sock) and walk the operator through its prompts. Ignored with --sim.
    #[arg(long, value_name = "SOCKET", env = "DYRET_SOCKET")]
    pub socket: Option<PathBuf>,
    /// Where the distance walked comes from (with the daemon; --sim always uses the simulator's
    /// ground truth).
    #[arg(long, value_enum, default_value_t = PositionArg::SimGroundTruth, conflicts_with = "sim")]
    pub position_source: PositionArg,
    /// Evaluation timeout, s (the paper's 10 s; shorter for quick tests).
    #[arg(long, default_value_t = 10.0, hide = true)]
    pub timeout_s: f64,
    /// Threads evaluating a generation in parallel, one simulated world each (0: all cores).
    /// The result is the same for any number; runs with morphology use one.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print the summary as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// On the simulated robot: no sensor noise or randomisation (the exact, noiseless
    /// simulator); the experiment id ends in `-nonoise`.
    #[arg(long)]
    pub no_noise: bool,
    /// The ground of the simulated robot: `flat`, `rough:H_MM` (a seeded height field with
    /// node heights up to H mm) or `slope:DEG` (uphill forward). With --sim; recorded in
    /// config.json, and in the id when not flat.
    #[arg(long, default_value = "flat", value_parser = terrain)]
    pub terrain: dyret::supervisor::Terrain,
    /// The evolutionary operators.
    #[command(flatten)]
    pub operators: super::operators::OperatorArgs,
}

/// Parses `--terrain`.
pub(super) fn terrain(s: &str) -> Result<dyret::supervisor::Terrain, String> {
    s.parse()
        .map_err(|e: dyret::supervisor::terrain::TerrainError| e.to_string())
}

/// `--position-source`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PositionArg {
    /// The simulator's ground truth (a daemon running the simulated robot).
    SimGroundTruth,
    /// The operator measures and enters the distance after each walk.
    Operator,
    /// Motion capture (the daemon's `[mocap]`: OptiTrack Motive over NatNet, or its emulation on
    /// a simulated daemon): distances measured by the daemon, walks end at 1 m.
    MotionCapture,
}

/// Arguments of `dyret experiments`.
#[derive(clap::Args, Debug)]
pub struct ExperimentsArgs {
    /// State directory holding the experiment directories.
    #[arg(
        long = "state-dir",
        visible_alias = "dir",
        value_name = "DIR",
        default_value = "experiments"
    )]
    pub dir: PathBuf,
    /// One JSON object per experiment, one per line.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `dyret experiment`.
#[derive(clap::Args, Debug)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    command: ExperimentCommand,
}

#[derive(clap::Subcommand, Debug)]
enum ExperimentCommand {
    /// Show one experiment (its id under --state-dir, or a directory path).
    Show {
        /// Experiment id or directory.
        experiment: String,
        /// State directory holding the experiment directories.
        #[arg(
            long = "state-dir",
            visible_alias = "dir",
            value_name = "DIR",
            default_value = "experiments"
        )]
        dir: PathBuf,
        /// Print the whole view (configuration, front, counters) as JSON.
        #[arg(long)]
        json: bool,
    },
}

impl EvolveArgs {
    /// The complexity the run starts at.
    pub fn start_complexity(&self) -> f64 {
        match &self.complexity_schedule {
            Some(s) => s.start,
            None => self.complexity.unwrap_or(0.0),
        }
    }
}

fn default_id(args: &EvolveArgs, prefix: &str) -> String {
    let complexity = match &args.complexity_schedule {
        Some(s) => s.id_part(),
        None => format!("c{}", args.start_complexity()),
    };
    let mut id = format!("{prefix}-{complexity}-e{}-s{}", args.evaluations, args.seed);
    if let Some(p) = args.population {
        id.push_str(&format!("-p{p}"));
    }
    if args.morphology {
        id.push_str("-m");
    }
    if args.timeout_s != 10.0 {
        id.push_str(&format!("-t{}", args.timeout_s));
    }
    if args.no_noise {
        id.push_str("-nonoise");
    }
    id.push_str(&args.terrain.id_suffix());
    id.push_str(&args.operators.id_suffix());
    id
}

/// The experiment the flags describe.
pub(super) fn build_config(
    args: &EvolveArgs,
    prefix: &str,
    description: &str,
) -> anyhow::Result<ExperimentConfig> {
    let id = args.id.clone().unwrap_or_else(|| default_id(args, prefix));
    let mut config =
        ExperimentConfig::new(&id, args.start_complexity(), args.evaluations, args.seed);
    if let Some(s) = &args.complexity_schedule {
        config.complexity_schedule = s.steps.clone();
    }
    config.population = args.population;
    config.morphology = args.morphology;
    config.evaluation.timeout_s = args.timeout_s;
    config.sim_noise = !args.no_noise;
    config.terrain = args.terrain;
    args.operators.apply(&mut config);
    config.description = description.into();
    config.validate().context("the experiment's settings")?;
    Ok(config)
}

pub(super) fn print_summary(summary: &Summary, path: &Path) {
    print_result(
        &ResultLine {
            id: &summary.id,
            evaluations: summary.evaluations,
            generations: summary.generations,
            attempts: summary.attempts,
            faults: summary.faults,
            hypervolume: summary.hypervolume,
            reference: summary.reference,
        },
        &summary.pareto_front,
        path,
    );
}

struct ResultLine<'a> {
    id: &'a str,
    evaluations: u64,
    generations: u64,
    attempts: u64,
    faults: u64,
    hypervolume: f64,
    reference: [f64; 2],
}

fn print_result(r: &ResultLine<'_>, pareto_front: &[SummaryMember], path: &Path) {
    println!(
        "experiment {}: {}, {} ({}, {})",
        r.id,
        plural(r.evaluations, "evaluation"),
        plural(r.generations, "generation"),
        plural(r.attempts, "attempt"),
        plural(r.faults, "fault")
    );
    print!("final ");
    print_front(r.hypervolume, r.reference, pareto_front);
    println!("summary: {}", path.display());
}

/// The hypervolume line and the Pareto front, fastest first.
fn print_front(hypervolume: f64, reference: [f64; 2], pareto_front: &[SummaryMember]) {
    println!(
        "hypervolume: {hypervolume:.4} (reference: speed {} m/min, stability {})",
        reference[0], reference[1]
    );
    let mut front: Vec<&SummaryMember> = pareto_front.iter().collect();
    front.sort_by(|a, b| b.speed_m_per_min.total_cmp(&a.speed_m_per_min));
    println!("Pareto front ({}):", plural(front.len() as u64, "member"));
    println!("  {:>12}  {:>10}", "speed m/min", "stability");
    for m in front {
        println!("  {:>12.3}  {:>10.4}", m.speed_m_per_min, m.stability);
    }
}

/// Runs `dyret experiments`.
pub fn run_list(args: &ExperimentsArgs) -> anyhow::Result<()> {
    if !args.dir.is_dir() {
        bail!(
            "{}: no such state directory (experiments are kept under `--state-dir`, default \
             `experiments`; the daemon's is /var/lib/dyret)",
            args.dir.display()
        );
    }
    let listings = list_experiments(&args.dir)
        .with_context(|| format!("listing experiments in {}", args.dir.display()))?;
    if args.json {
        for l in &listings {
            let line = match &l.view {
                Ok(v) => serde_json::to_string(v)?,
                Err(e) => serde_json::to_string(&serde_json::json!({
                    "dir": l.dir,
                    "error": e.to_string(),
                }))?,
            };
            println!("{line}");
        }
        return Ok(());
    }
    if listings.is_empty() {
        println!("no experiments in {}", args.dir.display());
    }
    for l in listings {
        match l.view {
            Ok(v) => println!(
                "{:<32} {:<11} {:>5}/{:<5} evaluations  hypervolume {:.4}  {}",
                v.id,
                status_name(v.status),
                v.evaluations,
                v.budget,
                v.hypervolume,
                v.dir.display()
            ),
            Err(e) => println!("{:<32} unreadable: {e}", l.dir.display()),
        }
    }
    Ok(())
}

/// The status as the listing and `experiment show` print it.
fn status_name(status: Status) -> String {
    super::control::state_name(&status)
}

/// Runs `dyret experiment …`.
pub fn run_experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    match &args.command {
        ExperimentCommand::Show {
            experiment,
            dir,
            json,
        } => {
            let as_path = Path::new(experiment);
            let path = if as_path.join("config.json").exists() {
                as_path.to_path_buf()
            } else {
                dir.join(experiment)
            };
            if !path.join("config.json").exists() {
                bail!(
                    "no experiment {experiment:?}: neither a directory holding config.json nor \
                     an id under {} (list them with `dyret experiments --state-dir {}`)",
                    dir.display(),
                    dir.display()
                );
            }
            let view: ExperimentView = show_experiment(&path)
                .with_context(|| format!("reading experiment {}", path.display()))?;
            if *json {
                println!("{}", serde_json::to_string_pretty(&view)?);
            } else {
                print_view(&view);
            }
            Ok(())
        }
    }
}

/// `dyret experiment show` for people: where it stands, its settings, its front so far.
fn print_view(v: &ExperimentView) {
    let c = &v.config;
    println!("experiment {} in {}", v.id, v.dir.display());
    println!(
        "status:      {}, {}/{} evaluations, generation {}",
        status_name(v.status),
        v.evaluations,
        v.budget,
        v.generation
    );
    println!(
        "settings:    complexity {}, population {}, seed {}{}, position source {}",
        c.complexity_text(),
        c.population_text().unwrap_or_else(|e| format!("({e})")),
        c.seed,
        if c.morphology { ", morphology" } else { "" },
        super::control::state_name(&c.position_source),
    );
    println!(
        "attempts:    {} ({}, {})",
        v.attempts,
        plural(v.faults, "fault"),
        plural(v.discarded, "discard")
    );
    if v.torn_bytes > 0 {
        println!(
            "journal:     a torn last line ({} bytes), cut off when it resumes",
            v.torn_bytes
        );
    }
    print_front(v.hypervolume, PAPER_REFERENCE, &v.pareto_front);
    println!("(--json for everything)");
}

/// The key that answers `action` at a prompt (Enter: the empty line).
fn key_of(action: OperatorAction) -> &'static str {
    match action {
        OperatorAction::Continue | OperatorAction::Resume => "",
        OperatorAction::Retry => "r",
        OperatorAction::Discard => "d",
        OperatorAction::CoolDown => "c",
        OperatorAction::RestartServos => "s",
        OperatorAction::RehomeActuators => "h",
        OperatorAction::Pause => "p",
        OperatorAction::Abort => "a",
    }
}

fn describe(action: OperatorAction) -> &'static str {
    match action {
        OperatorAction::Continue => "continue",
        OperatorAction::Resume => "resume",
        OperatorAction::Retry => "retry",
        OperatorAction::Discard => "discard",
        OperatorAction::CoolDown => "cool down",
        OperatorAction::RestartServos => "restart servos",
        OperatorAction::RehomeActuators => "re-home actuators",
        OperatorAction::Pause => "pause",
        OperatorAction::Abort => "abort",
    }
}

/// What Enter means at `prompt`.
fn enter_action(prompt: &Prompt) -> Option<OperatorAction> {
    if prompt.kind == PromptKind::Paused && prompt.actions.contains(&OperatorAction::Resume) {
        return Some(OperatorAction::Resume);
    }
    [OperatorAction::Continue, OperatorAction::Resume]
        .into_iter()
        .find(|a| prompt.actions.contains(a))
}

/// The instruction line of `prompt`, e.g. "Reset the robot to the start pose, then press Enter
/// (r = retry, d = discard, c = cool down, p = pause, a = abort)".
fn instruction(prompt: &Prompt) -> String {
    let lead = if prompt.wants_distance {
        "Measure the distance walked and type it in metres, then press Enter"
    } else {
        match prompt.kind {
            PromptKind::Reset => "Reset the robot to the start pose, then press Enter",
            PromptKind::AfterEvaluation => "Press Enter to keep the result",
            PromptKind::Fault => "Press Enter to try again",
            PromptKind::Paused => "Paused: press Enter to resume",
        }
    };
    let enter = enter_action(prompt);
    let keys: Vec<String> = prompt
        .actions
        .iter()
        .filter(|a| Some(**a) != enter && !key_of(**a).is_empty())
        .map(|a| format!("{} = {}", key_of(*a), describe(*a)))
        .collect();
    if keys.is_empty() {
        lead.to_string()
    } else {
        format!("{lead} ({})", keys.join(", "))
    }
}

/// Reads the operator's answer to `prompt` from `input`, writing the prompt and any complaint to
/// `out`; asks again until the answer is one the prompt offers. `None` at the end of the input.
///
/// # Errors
/// Reading or writing failed.
pub fn ask_prompt<R: BufRead, W: Write>(
    prompt: &Prompt,
    input: &mut R,
    out: &mut W,
) -> std::io::Result<Option<(OperatorAction, Option<f64>)>> {
    writeln!(
        out,
        "\n[{} · generation {} · candidate {} · {}/{} evaluations]",
        prompt.experiment, prompt.generation, prompt.candidate, prompt.evaluations, prompt.budget
    )?;
    writeln!(out, "{}", prompt.message)?;
    let instruction = instruction(prompt);
    loop {
        write!(out, "{instruction}: ")?;
        out.flush()?;
        let mut line = String::new();
        if input.read_line(&mut line)? == 0 {
            writeln!(out)?;
            return Ok(None);
        }
        let answer = line.trim().to_lowercase();
        if prompt.wants_distance {
            if let Ok(d) = answer.parse::<f64>() {
                if d.is_finite() && prompt.actions.contains(&OperatorAction::Continue) {
                    return Ok(Some((OperatorAction::Continue, Some(d))));
                }
            }
        }
        let chosen = if answer.is_empty() {
            if prompt.wants_distance {
                None
            } else {
                enter_action(prompt)
            }
        } else {
            prompt.actions.iter().copied().find(|a| {
                let key = key_of(*a);
                (!key.is_empty() && answer == key)
                    || answer == describe(*a)
                    || answer == dyret::daemon::operator::action_name(*a)
            })
        };
        match chosen {
            Some(OperatorAction::Continue) if prompt.wants_distance => {
                writeln!(out, "type the distance walked in metres (e.g. 1.25)")?;
            }
            Some(action) => return Ok(Some((action, None))),
            None if prompt.wants_distance => {
                writeln!(
                    out,
                    "not a distance: {:?}; type metres, e.g. 1.25",
                    line.trim()
                )?;
            }
            None => writeln!(out, "not an answer here: {:?}", line.trim())?,
        }
    }
}

/// At a terminal, throws away what was typed before the prompt is shown: an Enter pressed twice
/// at one reset prompt must not answer the next one (the robot would walk unreset). Piped input
/// (scripts, tests) is kept: it is meant for the prompts in order. In canonical mode a terminal
/// read returns one line, so the lock's buffer holds nothing between prompts.
fn discard_typeahead(stdin: &std::io::Stdin) {
    use std::io::IsTerminal;
    if stdin.is_terminal() {
        // Nothing to do if it fails: the prompt still works, only without the flush.
        let _ = rustix::termios::tcflush(stdin, rustix::termios::QueueSelector::IFlush);
    }
}

/// How long a prompt seen in `status` may wait for its own event before it is answered from the
/// status (it was pending before this command subscribed).
const PROMPT_EVENT_GRACE: Duration = Duration::from_millis(500);

/// `dyret evolve --socket`: submits the experiment and follows it.
/// Runs `dyret evolve` without `--sim`: through the daemon.
pub(super) fn run_socket(args: &EvolveArgs) -> anyhow::Result<()> {
    let socket = args
        .socket
        .clone()
        .unwrap_or_else(|| DaemonConfig::default().paths.socket);
    // The settings are checked before anything is asked of the daemon.
    build_config(args, "robot", "dyret evolve --socket")?;
    let mut client = Client::connect(&socket).map_err(|e| match e {
        ClientError::Connect {
            problem: ConnectProblem::Missing { .. } | ConnectProblem::Refused { .. },
            ..
        } if cfg!(feature = "sim") => anyhow::Error::new(e).context(
            "no daemon to run the experiment on; to evolve on the simulated robot in this \
             process instead, add --sim",
        ),
        e => e.into(),
    })?;
    // The default id says which robot: `robot-…` on the hardware, `sim-daemon-…` on a daemon
    // running the simulated robot (an in-process `--sim` run is `sim-…`).
    let prefix = match client.request(Request::Status) {
        Ok(Response::Status(report)) if report.backend == "sim" => "sim-daemon",
        _ => "robot",
    };
    let mut config = build_config(args, prefix, "dyret evolve --socket")?;
    config.position_source = match args.position_source {
        PositionArg::SimGroundTruth => PositionSource::SimGroundTruth,
        PositionArg::Operator => PositionSource::Operator,
        PositionArg::MotionCapture => PositionSource::MotionCapture,
    };
    let id = config.id.clone();
    let complexity = config.complexity_text();
    // Subscribe first, so that no prompt of the experiment is missed.
    client.request(Request::Subscribe)?;
    let view = match client.request(Request::ExperimentStart {
        config: Box::new(config),
    })? {
        Response::Experiment(view) => view,
        other => bail!("the daemon answered experiment_start with {other:?}"),
    };
    eprintln!(
        "experiment {id} in {} (daemon at {}): complexity {}, {}/{} evaluations done",
        view.dir.display(),
        socket.display(),
        complexity,
        view.evaluations,
        view.budget
    );
    // A prompt already pending (a resumed experiment waiting for the operator) has no event.
    let mut from_status: Option<(Prompt, Instant)> = match client.request(Request::Status) {
        Ok(Response::Status(report)) => report
            .prompt
            .filter(|p| p.experiment == id)
            .map(|p| (p, Instant::now() + PROMPT_EVENT_GRACE)),
        _ => None,
    };
    let bar = if std::io::stdout().is_terminal() {
        let bar = indicatif::ProgressBar::new(view.budget);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40.cyan/blue} {pos}/{len} evaluations, {elapsed_precise} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_position(view.evaluations);
    bar.set_message(format!("hypervolume {:.4}", view.hypervolume));
    let stdin = std::io::stdin();
    loop {
        let wait = from_status
            .as_ref()
            .map_or(Duration::from_secs(1), |(_, t)| {
                t.saturating_duration_since(Instant::now())
            });
        let event = match client.next_event(wait) {
            Ok(e) => e,
            Err(ClientError::Closed) => {
                bar.abandon();
                bail!(
                    "the daemon closed the connection; the experiment stays in the daemon: run \
                     the same command again to follow it"
                );
            }
            Err(e) => return Err(e.into()),
        };
        let prompt = match event {
            None => match from_status.take() {
                Some((p, t)) if Instant::now() >= t => Some(p),
                other => {
                    from_status = other;
                    None
                }
            },
            Some(Event::Prompt(p)) if p.experiment == id => {
                if from_status.as_ref().is_some_and(|(q, _)| *q == p) {
                    from_status = None;
                }
                Some(p)
            }
            Some(Event::Evaluation {
                experiment,
                evaluations,
                budget,
                hypervolume,
                detail,
            }) if experiment == id => {
                bar.set_length(budget);
                bar.set_position(evaluations);
                bar.set_message(format!("hypervolume {hypervolume:.4}"));
                bar.println(format!("{evaluations}/{budget}: {detail}"));
                None
            }
            Some(Event::ExperimentEnded { view, reason }) if view.id == id => {
                bar.finish_and_clear();
                return finish_socket(args, &view, &reason);
            }
            Some(Event::Fault { fault, detail, .. }) => {
                bar.println(format!("fault ({fault:?}): {detail}"));
                None
            }
            Some(Event::Action {
                experiment,
                by,
                detail,
                ..
            }) if experiment == id && by != "operator" => {
                // Automatic decisions (a policy retry, a cool-down) and maintenance outcomes.
                bar.println(format!("{by}: {detail}"));
                None
            }
            Some(Event::PromptAnswered {
                seq,
                action,
                origin: Some(origin),
            }) if origin != terminal_origin() => {
                bar.println(format!(
                    "prompt {seq} answered {} by {origin}",
                    dyret::daemon::operator::action_name(action)
                ));
                None
            }
            Some(Event::Warning { detail }) => {
                bar.println(format!("warning: {detail}"));
                None
            }
            Some(Event::Lagged { missed }) => {
                bar.println(format!("(missed {missed} events)"));
                if let Ok(Response::Status(report)) = client.request(Request::Status) {
                    from_status = report
                        .prompt
                        .filter(|p| p.experiment == id)
                        .map(|p| (p, Instant::now() + PROMPT_EVENT_GRACE));
                }
                None
            }
            Some(_) => None,
        };
        let Some(prompt) = prompt else { continue };
        loop {
            let answer = bar.suspend(|| {
                discard_typeahead(&stdin);
                let mut input = stdin.lock();
                ask_prompt(&prompt, &mut input, &mut std::io::stderr())
            })?;
            let Some((action, distance_m)) = answer else {
                bar.abandon();
                bail!(
                    "stdin closed; the experiment waits at the prompt in the daemon: run the \
                     same command again to answer it"
                );
            };
            match client.request(Request::Operator {
                action,
                distance_m,
                prompt: Some(prompt.seq),
                origin: Some(terminal_origin()),
            }) {
                Ok(_) => break,
                Err(ClientError::Api(e)) if e.kind == ErrorKind::InvalidArgument => {
                    bar.println(format!("the daemon refused that: {}", e.message));
                }
                Err(ClientError::Api(e)) => {
                    // Answered elsewhere (another client) or gone: follow the next prompt.
                    bar.println(format!("not answered: {}", e.message));
                    break;
                }
                Err(e) => return Err(e.into()),
            }
        }
    }
}

/// This terminal as the journal names who answered: `terminal <user>@<host> pid <pid>`.
fn terminal_origin() -> String {
    let user = std::env::var("USER").unwrap_or_else(|_| "?".into());
    let host = rustix::system::uname()
        .nodename()
        .to_string_lossy()
        .into_owned();
    format!("terminal {user}@{host} pid {}", std::process::id())
}

/// Prints the end of a daemon-run experiment as `--sim` does.
fn finish_socket(args: &EvolveArgs, view: &ExperimentView, reason: &str) -> anyhow::Result<()> {
    let summary_path = view.dir.join("summary.json");
    if reason != "finished" {
        bail!(
            "the experiment ended: {reason} ({}/{} evaluations; the same command resumes it)",
            view.evaluations,
            view.budget
        );
    }
    // The daemon's summary.json, when this user may read it, is exactly what --sim prints.
    let summary: Option<Summary> = std::fs::read(&summary_path)
        .ok()
        .and_then(|bytes| serde_json::from_slice(&bytes).ok());
    match (summary, args.json) {
        (Some(summary), true) => println!("{}", serde_json::to_string_pretty(&summary)?),
        (Some(summary), false) => print_summary(&summary, &summary_path),
        (None, true) => println!("{}", serde_json::to_string_pretty(view)?),
        (None, false) => print_result(
            &ResultLine {
                id: &view.id,
                evaluations: view.evaluations,
                generations: view.generation,
                attempts: view.attempts,
                faults: view.faults,
                hypervolume: view.hypervolume,
                reference: PAPER_REFERENCE,
            },
            &view.pareto_front,
            &summary_path,
        ),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prompt(kind: PromptKind, actions: &[OperatorAction], wants_distance: bool) -> Prompt {
        Prompt {
            kind,
            experiment: "exp".into(),
            generation: 1,
            candidate: 9,
            evaluations: 3,
            budget: 16,
            message: "the message".into(),
            actions: actions.to_vec(),
            wants_distance,
            start_offset: None,
            seq: 4,
        }
    }

    const ALL: &[OperatorAction] = &[
        OperatorAction::Continue,
        OperatorAction::Retry,
        OperatorAction::Discard,
        OperatorAction::CoolDown,
        OperatorAction::Pause,
        OperatorAction::Abort,
    ];

    fn answer(p: &Prompt, script: &str) -> (Option<(OperatorAction, Option<f64>)>, String) {
        let mut out = Vec::new();
        let got = ask_prompt(p, &mut script.as_bytes(), &mut out).unwrap();
        (got, String::from_utf8(out).unwrap())
    }

    #[test]
    fn reset_prompt_reads_keys() {
        let p = prompt(PromptKind::Reset, ALL, false);
        let (got, out) = answer(&p, "\n");
        assert_eq!(got, Some((OperatorAction::Continue, None)));
        assert!(out.contains(
            "Reset the robot to the start pose, then press Enter (r = retry, d = discard, \
             c = cool down, p = pause, a = abort)"
        ));
        assert!(out.contains("the message"));
        assert_eq!(answer(&p, "r\n").0, Some((OperatorAction::Retry, None)));
        assert_eq!(answer(&p, " D \n").0, Some((OperatorAction::Discard, None)));
        assert_eq!(answer(&p, "abort\n").0, Some((OperatorAction::Abort, None)));
        assert_eq!(
            answer(&p, "cool down\n").0,
            Some((OperatorAction::CoolDown, None))
        );
        // Nonsense, then a valid answer: asked again.
        let (got, out) = answer(&p, "x\nh\np\n");
        assert_eq!(got, Some((OperatorAction::Pause, None)));
        assert_eq!(out.matches("not an answer here").count(), 2);
        // End of input.
        assert_eq!(answer(&p, "").0, None);
        assert_eq!(answer(&p, "zz\n").0, None);
    }

    #[test]
    fn distance_prompt_asks_for_metres() {
        let p = prompt(
            PromptKind::AfterEvaluation,
            &[OperatorAction::Continue, OperatorAction::Discard],
            true,
        );
        let (got, out) = answer(&p, "\nfar\n1.25\n");
        assert_eq!(got, Some((OperatorAction::Continue, Some(1.25))));
        assert!(out.contains("Measure the distance walked"));
        assert!(out.contains("not a distance"));
        assert_eq!(answer(&p, "d\n").0, Some((OperatorAction::Discard, None)));
        assert_eq!(
            answer(&p, "-0.5\n").0,
            Some((OperatorAction::Continue, Some(-0.5)))
        );
    }

    #[test]
    fn paused_prompt_resumes_on_enter() {
        let p = prompt(
            PromptKind::Paused,
            &[
                OperatorAction::Resume,
                OperatorAction::Continue,
                OperatorAction::CoolDown,
                OperatorAction::Abort,
            ],
            false,
        );
        let (got, out) = answer(&p, "\n");
        assert_eq!(got, Some((OperatorAction::Resume, None)));
        assert!(out.contains("Paused: press Enter to resume (c = cool down, a = abort)"));
        // Retry is not offered while paused.
        assert_eq!(answer(&p, "r\na\n").0, Some((OperatorAction::Abort, None)));
    }
}
