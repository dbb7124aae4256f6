//! The daemon on the simulated robot, in-process through `Service::handle` / `subscribe`, at the
//! fastest simulated speed: start-up to the rest pose, a 30 s walk, injected faults, a stall that
//! trips the servos' bus watchdog, commanded positions within the calibrated limits, and the
//! e-stop within one tick.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use dyret::config::DaemonConfig;
use dyret::daemon::api::{Event, FaultKind, Request, Response, RobotState, Service, StatusReport};
use dyret::daemon::control_loop::SimSpeed;
use dyret::daemon::Daemon;
use dyret::robot::{Calibration, Joint, JOINT_COUNT};
use dyret_firmware_protocol::control_table::mx;
use dyret_sim::devices::EmulatedServo;
use dyret_sim::world::PhysicsPlant;
use dyret_sim::Fault;
use proptest::prelude::*;

fn start() -> Daemon {
    start_with(DaemonConfig::default())
}

fn start_with(config: DaemonConfig) -> Daemon {
    Daemon::start_sim(
        config,
        Calibration::nominal(),
        SimSpeed::Max,
        Arc::new(AtomicBool::new(false)),
    )
    .expect("start-up")
}

fn status(d: &Daemon) -> StatusReport {
    match d.service().handle(Request::Status).expect("status") {
        Response::Status(s) => *s,
        other => panic!("{other:?}"),
    }
}

fn wait_state(d: &Daemon, want: RobotState, wall: Duration) -> StatusReport {
    let end = Instant::now() + wall;
    loop {
        let s = status(d);
        if s.state == want {
            return s;
        }
        assert!(
            Instant::now() < end,
            "state {:?} ({:?}), wanted {want:?}",
            s.state,
            s.reason
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn truth_y(d: &Daemon) -> f64 {
    d.sim_robot()
        .unwrap()
        .with_plant_as::<PhysicsPlant, _>(|p| p.ground_truth().position_m[1])
        .unwrap()
}

fn walk(d: &Daemon, duration_s: f64) -> Result<Response, dyret::daemon::api::ApiError> {
    d.service().handle(Request::Walk {
        complexity: 0.0,
        genotype: None,
        duration_s,
    })
}

fn next_fault(
    rx: &mut tokio::sync::broadcast::Receiver<Event>,
    wall: Duration,
) -> (FaultKind, String, bool) {
    let end = Instant::now() + wall;
    while Instant::now() < end {
        match rx.try_recv() {
            Ok(Event::Fault {
                fault,
                detail,
                evaluation_invalidated,
                ..
            }) => return (fault, detail, evaluation_invalidated),
            Ok(_) => {}
            Err(tokio::sync::broadcast::error::TryRecvError::Empty) => {
                std::thread::sleep(Duration::from_millis(2))
            }
            Err(e) => panic!("{e}"),
        }
    }
    panic!("no fault event");
}

#[test]
fn start_up_rests_then_the_default_gait_walks_forward_for_30_s() {
    let d = start();
    let s = wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    assert_eq!(s.servos.len(), JOINT_COUNT);
    assert!(s.servos.iter().all(|v| v.torque_on));
    let y0 = truth_y(&d);
    let mut events = d.service().subscribe();
    walk(&d, 30.0).expect("walk");
    wait_state(&d, RobotState::Walking, Duration::from_secs(2));
    wait_state(&d, RobotState::Holding, Duration::from_secs(120));
    let y1 = truth_y(&d);
    let mut ended = None;
    while let Ok(e) = events.try_recv() {
        if let Event::WalkEnded {
            distance_m,
            reason,
            elapsed_s,
        } = e
        {
            ended = Some((distance_m, reason, elapsed_s));
        }
    }
    let (distance, reason, elapsed) = ended.expect("walk ended event");
    eprintln!(
        "walked {:?} m in {elapsed:.2} s ({reason}); truth Δy {:.3}",
        distance,
        y1 - y0
    );
    assert_eq!(reason, "done");
    assert!(elapsed >= 29.9);
    assert!(y1 - y0 > 0.15, "walked {} m", y1 - y0);
    // The loop ran the walk's 3000 ticks (the snapshot read at the walk's end may be the one the
    // change to holding published, before that tick was counted).
    let s = status(&d);
    assert!(s.timing.ticks >= 3000, "{:?}", s.timing);
    d.shutdown();
}

fn fault_then_recover(
    inject: impl Fn(&Daemon),
    clear: impl Fn(&Daemon),
    want: FaultKind,
    safe: RobotState,
) {
    let d = start();
    wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    let mut events = d.service().subscribe();
    walk(&d, 20.0).expect("walk");
    wait_state(&d, RobotState::Walking, Duration::from_secs(2));
    std::thread::sleep(Duration::from_millis(100));
    inject(&d);
    let (kind, detail, invalidated) = next_fault(&mut events, Duration::from_secs(30));
    eprintln!("{kind:?}: {detail}");
    assert_eq!(kind, want, "{detail}");
    assert!(invalidated);
    wait_state(&d, safe, Duration::from_secs(5));
    // Still answering.
    let _ = status(&d);
    assert!(walk(&d, 1.0).is_err(), "walked during the fault");
    if safe == RobotState::CoolingDown {
        wait_state(&d, RobotState::Idle, Duration::from_secs(60));
    }
    clear(&d);
    if safe != RobotState::Holding {
        d.service().handle(Request::Rest).expect("rest");
    }
    // Walk again once the fault has cleared.
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        match walk(&d, 1.0) {
            Ok(_) => break,
            Err(e) => {
                assert!(Instant::now() < end, "cannot walk again: {e:?}");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    wait_state(&d, RobotState::Holding, Duration::from_secs(30));
    d.shutdown();
}

#[test]
fn a_silent_servo_is_a_communication_fault_and_clears() {
    fault_then_recover(
        |d| {
            d.sim_robot()
                .unwrap()
                .inject(Fault::Silence {
                    id: 7,
                    silent: true,
                })
                .unwrap()
        },
        |d| {
            d.sim_robot()
                .unwrap()
                .inject(Fault::Silence {
                    id: 7,
                    silent: false,
                })
                .unwrap()
        },
        FaultKind::Communication,
        RobotState::Holding,
    );
}

#[test]
fn corrupted_bytes_are_a_communication_fault_and_clear() {
    fault_then_recover(
        |d| {
            d.sim_robot()
                .unwrap()
                .inject(Fault::RandomReplyCorruption {
                    id: Some(3),
                    seed: 7,
                    drop_probability: 0.0,
                    flip_probability: 0.5,
                })
                .unwrap()
        },
        |d| d.sim_robot().unwrap().clear_faults(),
        FaultKind::Communication,
        RobotState::Holding,
    );
}

#[test]
fn a_stalled_imu_is_a_stale_imu_fault_and_clears() {
    fault_then_recover(
        |d| {
            d.sim_robot()
                .unwrap()
                .inject(Fault::StallImu {
                    duration: Duration::from_secs(1),
                })
                .unwrap()
        },
        |_| {},
        FaultKind::ImuStale,
        RobotState::Holding,
    );
}

#[test]
fn overheating_cools_down_with_torque_off_then_walks_again() {
    fault_then_recover(
        |d| {
            d.sim_robot()
                .unwrap()
                .with_plant_as::<PhysicsPlant, _>(|p| p.set_temperature(4, 72.0))
                .unwrap()
        },
        // With torque off the robot sank to the ground: the operator stands it up again.
        |d| {
            d.sim_robot()
                .unwrap()
                .with_plant_as::<PhysicsPlant, _>(|p| p.reset())
                .unwrap()
        },
        FaultKind::Overheated,
        RobotState::CoolingDown,
    );
}

#[test]
fn a_hardware_alert_holds_and_the_daemon_keeps_answering() {
    let d = start();
    wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    let mut events = d.service().subscribe();
    walk(&d, 20.0).expect("walk");
    wait_state(&d, RobotState::Walking, Duration::from_secs(2));
    d.sim_robot()
        .unwrap()
        .inject(Fault::HardwareAlert { id: 5, bits: 0x20 })
        .unwrap();
    let (kind, detail, invalidated) = next_fault(&mut events, Duration::from_secs(10));
    assert_eq!(kind, FaultKind::HardwareAlert, "{detail}");
    assert!(detail.contains("servo 5"), "{detail}");
    assert!(invalidated);
    let s = wait_state(&d, RobotState::Holding, Duration::from_secs(5));
    assert_eq!(s.servos[5].hardware_error, 0x20);
    assert!(walk(&d, 1.0).is_err());
    d.shutdown();
}

#[test]
fn a_stuck_actuator_is_a_fault() {
    let d = start();
    wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    let mut events = d.service().subscribe();
    d.sim_robot()
        .unwrap()
        .with_plant_as::<PhysicsPlant, _>(|p| p.jam_actuator(0, true))
        .unwrap();
    d.service()
        .command(dyret::daemon::control_loop::Command::SetLegLengths(
            [10.0; 8],
        ))
        .expect("lengths");
    let (kind, detail, _) = next_fault(&mut events, Duration::from_secs(30));
    assert_eq!(kind, FaultKind::StuckActuator, "{detail}");
    let _ = status(&d);
    d.shutdown();
}

fn servo_torque_and_goal(d: &Daemon, id: u8) -> (u8, i64) {
    d.sim_robot()
        .unwrap()
        .with_device::<EmulatedServo, _>(id, |s| {
            let m = s.memory();
            let a = usize::from(mx::GOAL_POSITION.address);
            (
                m[usize::from(mx::TORQUE_ENABLE.address)],
                i64::from(i32::from_le_bytes([m[a], m[a + 1], m[a + 2], m[a + 3]])),
            )
        })
        .unwrap()
}

fn servo_byte(d: &Daemon, id: u8, address: u16) -> u8 {
    d.sim_robot()
        .unwrap()
        .with_device::<EmulatedServo, _>(id, |s| s.memory()[usize::from(address)])
        .unwrap()
}

#[test]
fn a_stall_longer_than_the_bus_watchdog_ends_the_walk_and_re_arms_it() {
    let d = start();
    wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    let armed = DaemonConfig::default().servo_settings.bus_watchdog_raw();
    assert!(armed > 0);
    assert_eq!(servo_byte(&d, 4, mx::BUS_WATCHDOG.address), armed);
    let mut events = d.service().subscribe();
    walk(&d, 20.0).expect("walk");
    wait_state(&d, RobotState::Walking, Duration::from_secs(2));
    // The host silent for 300 ms of simulated time, as the servos see a stalled loop: every
    // watchdog trips, the servos stop and refuse goals.
    d.sim_robot()
        .unwrap()
        .advance_by(Duration::from_millis(300));
    let (kind, detail, invalidated) = next_fault(&mut events, Duration::from_secs(20));
    assert_eq!(kind, FaultKind::Communication, "{detail}");
    assert!(detail.contains("bus watchdog (100 ms) tripped"), "{detail}");
    assert!(detail.contains("re-armed"), "{detail}");
    assert!(invalidated, "the walk was running");
    wait_state(&d, RobotState::Holding, Duration::from_secs(5));
    // Every watchdog armed again. Polled: now and then (about 1 run in 20 under load) a servo
    // still reads tripped when the state is already Holding, and the daemon's periodic check
    // re-arms it a few ticks later.
    let end = Instant::now() + Duration::from_secs(10);
    loop {
        let bytes: Vec<u8> = (0..12)
            .map(|id| servo_byte(&d, id, mx::BUS_WATCHDOG.address))
            .collect();
        if bytes.iter().all(|b| *b == armed) {
            break;
        }
        assert!(Instant::now() < end, "watchdogs not re-armed: {bytes:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Goals take effect again: a new walk moves the goals.
    let g0 = servo_torque_and_goal(&d, 1).1;
    walk(&d, 2.0).expect("walk after the re-arm");
    wait_state(&d, RobotState::Walking, Duration::from_secs(2));
    let end = Instant::now() + Duration::from_secs(20);
    while servo_torque_and_goal(&d, 1).1 == g0 {
        assert!(
            Instant::now() < end,
            "the goals did not change after the re-arm"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    d.shutdown();
}

#[test]
fn the_estop_takes_effect_within_one_tick() {
    let d = start();
    wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    let mut events = d.service().subscribe();
    walk(&d, 20.0).expect("walk");
    std::thread::sleep(Duration::from_millis(50));
    d.service().handle(Request::Estop).expect("estop");
    for id in 0..12 {
        assert_eq!(
            servo_torque_and_goal(&d, id).0,
            0,
            "servo {id} torque still on"
        );
    }
    let mut seen = false;
    while let Ok(e) = events.try_recv() {
        if let Event::Estop {
            requested_tick,
            effective_tick,
            source,
        } = e
        {
            assert_eq!(source, "socket");
            assert!(effective_tick >= requested_tick && effective_tick - requested_tick <= 1);
            seen = true;
        }
    }
    assert!(seen);
    assert!(
        status(&d).estopped
            || wait_state(&d, RobotState::Estopped, Duration::from_secs(1)).estopped
    );
    assert!(walk(&d, 1.0).is_err());
    d.service()
        .handle(Request::Rest)
        .expect("rest clears the latch");
    wait_state(&d, RobotState::Resting, Duration::from_secs(1));
    d.shutdown();
}

#[test]
fn walks_and_experiments_above_the_complexity_cap_are_refused() {
    let d = start();
    wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    assert_eq!(DaemonConfig::default().limits.max_complexity, 0.5);
    let err = d
        .service()
        .handle(Request::Walk {
            complexity: 0.6,
            genotype: None,
            duration_s: 1.0,
        })
        .unwrap_err();
    assert!(
        err.message.contains("limits.max_complexity"),
        "{}",
        err.message
    );
    let refused = |config: dyret::supervisor::ExperimentConfig| {
        d.service()
            .handle(Request::ExperimentStart {
                config: Box::new(config),
            })
            .unwrap_err()
    };
    let config = dyret::supervisor::ExperimentConfig::new("over-cap", 0.7, 64, 1);
    let err = refused(config);
    assert!(
        err.message.contains("limits.max_complexity"),
        "{}",
        err.message
    );
    // A schedule that starts below the cap and widens above it is refused too.
    let mut config = dyret::supervisor::ExperimentConfig::new("schedule-over-cap", 0.1, 128, 1);
    config.set_complexity_schedule("0:0.1,64:0.6").unwrap();
    config.validate().expect("a valid schedule");
    let err = refused(config);
    assert!(
        err.message.contains("schedule reaches complexity 0.6")
            && err.message.contains("limits.max_complexity"),
        "{}",
        err.message
    );
    // Terrain is the simulated world's, and this daemon's floor is flat.
    let mut config = dyret::supervisor::ExperimentConfig::new("rough", 0.2, 64, 1);
    config.terrain = "rough:20".parse().unwrap();
    let err = refused(config);
    assert!(err.message.contains("terrain rough:20"), "{}", err.message);
    // At the cap a walk runs.
    d.service()
        .handle(Request::Walk {
            complexity: 0.5,
            genotype: None,
            duration_s: 1.0,
        })
        .expect("a walk at the cap");
    wait_state(&d, RobotState::Walking, Duration::from_secs(2));
    d.shutdown();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, .. ProptestConfig::default() })]
    #[test]
    fn commanded_positions_stay_within_the_calibrated_limits(genes in prop::collection::vec(0.0f64..=1.0, 16)) {
        // Full complexity, the widest ranges: the safety cap raised to allow it.
        let mut config = DaemonConfig::default();
        config.limits.max_complexity = 1.0;
        let d = start_with(config);
        wait_state(&d, RobotState::Resting, Duration::from_secs(5));
        let cal = Calibration::nominal();
        d.service().handle(Request::Walk { complexity: 1.0, genotype: Some(genes), duration_s: 2.0 }).unwrap();
        let end = Instant::now() + Duration::from_secs(30);
        loop {
            for id in 0..12u8 {
                let (_, g) = servo_torque_and_goal(&d, id);
                let (lo, hi) = cal.limits_ticks(Joint::ALL[usize::from(id)]);
                prop_assert!(i64::from(lo.0) <= g && g <= i64::from(hi.0), "servo {id}: {g} outside {lo:?}..{hi:?}");
            }
            let s = status(&d);
            if s.state != RobotState::Walking || Instant::now() > end { break; }
        }
        d.shutdown();
    }
}

#[test]
fn the_calibration_reader_works_on_the_simulated_bus() {
    use dyret::robot::calibrate::JointReader;
    let robot = dyret_sim::SimRobot::dyret();
    let mut bus = dyret::dynamixel::DynamixelBus::new(robot.servo_port(), Default::default());
    let ids: [u8; JOINT_COUNT] = std::array::from_fn(|i| i as u8);
    let mut reader = dyret::daemon::startup::BusJointReader { bus: &mut bus, ids };
    reader.torque_off_all().unwrap();
    let p = reader.read_positions(&ids).unwrap();
    assert!(p.iter().all(Option::is_some), "{p:?}");
}

#[test]
fn preparing_leg_lengths_with_a_silent_board_ends_in_a_fault_not_a_hang() {
    use dyret::daemon::control_loop::{length_change_deadline_s, Command};
    use dyret::gait::{Complexity, Gait, Genotype, LegExtensions};
    use dyret::supervisor::EvalFault;
    let d = start();
    wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    let genotype = Genotype::from_slice(&[0.5; 16]).unwrap();
    let gait = Gait::new(
        &genotype,
        Complexity::new(0.0).unwrap(),
        LegExtensions::default(),
    );
    let lengths = [1.0; 8];
    // Once the loop has read the present lengths (polled, bounded).
    let end = Instant::now() + Duration::from_secs(10);
    let present = loop {
        if let Some(mm) = status(&d).actuator_lengths_mm {
            break mm;
        }
        assert!(Instant::now() < end, "no actuator lengths in the status");
        std::thread::sleep(Duration::from_millis(5));
    };
    let deadline_s = length_change_deadline_s(Some(&present), &lengths);
    assert!((10.0..13.0).contains(&deadline_s), "{deadline_s}");
    let (done, result) = std::sync::mpsc::sync_channel(1);
    d.service()
        .command(Command::PrepareEvaluation {
            gait: Box::new(gait),
            // 1 mm from the homed lengths: about a second at 1 mm/s, a deadline of 11.5 s.
            lengths_mm: Some(lengths),
            done,
        })
        .expect("prepare");
    // The lengths are commanded; from now on the board says nothing.
    d.sim_robot()
        .unwrap()
        .inject(Fault::Silence {
            id: 20,
            silent: true,
        })
        .unwrap();
    let t0 = status(&d).uptime_s;
    // Simulated time runs flat out: the deadline (loop time) comes in seconds of wall time.
    let got = result
        .recv_timeout(Duration::from_secs(120))
        .expect("the preparation ends");
    let waited = status(&d).uptime_s - t0;
    match got {
        Err(EvalFault::CommFailure { detail }) => {
            assert!(detail.contains("no length reading"), "{detail}")
        }
        other => panic!("expected a communication fault, got {other:?}"),
    }
    assert!(
        waited >= deadline_s - 0.5,
        "gave up after {waited} s of loop time (deadline {deadline_s} s)"
    );
    d.shutdown();
}

/// A daemon restarted without a power cycle finds the servos at the Status Return Level it set
/// (1: no reply to a write): start-up reads the level first instead of waiting for replies that
/// never come.
#[test]
fn start_up_after_a_restart_without_power_cycle_finds_the_servos_silent_to_writes() {
    let d = Daemon::start_sim_with(
        DaemonConfig::default(),
        Calibration::nominal(),
        SimSpeed::Max,
        Arc::new(AtomicBool::new(false)),
        |robot| {
            let mut bus = dyret::dynamixel::DynamixelBus::new(
                robot.servo_port(),
                dyret::dynamixel::BusConfig::default(),
            );
            for id in 0..12 {
                bus.write_field(id, &mx::STATUS_RETURN_LEVEL, 1)
                    .map_err(|e| e.to_string())?;
            }
            Ok(())
        },
    )
    .expect("start-up with the servos at Status Return Level 1");
    wait_state(&d, RobotState::Resting, Duration::from_secs(5));
    d.shutdown();
}
