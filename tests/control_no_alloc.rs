//! The I/O of a steady-state control tick on the simulated robot allocates nothing: sensing
//! (one Sync Read, the IMU samples), the gait's targets and the Sync Write of the goals — the
//! tick, the bus client, the IMU driver and the simulator behind them — counted by a wrapping
//! global allocator.

mod common;

use std::time::Duration;

use dyret::actuators::ActuatorBoard;
use dyret::control::{Clock, Robot, Sensed, SimClock};
use dyret::dynamixel::{BusConfig, DynamixelBus};
use dyret::gait::{Complexity, Gait, Genotype, JointTargets, LegExtensions};
use dyret::imu::{Mti30, MtiOptions};
use dyret::robot::Calibration;
use dyret::supervisor::SampleRecord;
use dyret_firmware_protocol::control_table::mx;
use dyret_sim::devices::mti::MtiConfig;
use dyret_sim::plant::SimplePlant;
use dyret_sim::{SimConfig, SimRobot};

use common::counting_alloc::{allocations, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The tick on the kinematic plant (the physics world allocates inside rapier while it steps, so
/// it would hide the tick's own count): every device, the mock bus, the IMU driver and the tick.
#[test]
fn a_steady_state_control_tick_allocates_nothing() {
    let (robot, _mti) = SimRobot::dyret_with_mti(
        SimplePlant::new(),
        SimConfig::default(),
        MtiConfig::default(),
    );
    let calibration = Calibration::nominal();
    let mut bus = DynamixelBus::new(robot.servo_port(), BusConfig::default());
    for id in calibration.servo_ids() {
        bus.ping(id).unwrap();
        bus.set_return_delay(id, Duration::ZERO).unwrap();
        bus.set_status_return_level(id, 1).unwrap();
    }
    let torque_on = calibration.servo_ids().map(|id| (id, 1));
    bus.sync_write_field(&mx::TORQUE_ENABLE, &torque_on)
        .unwrap();
    let imu = Mti30::open(robot.imu_port(), None, MtiOptions::default()).unwrap();
    let mut tick = Robot::new(bus, imu, ActuatorBoard::new(20), calibration);
    let gait = Gait::new(
        &Genotype::uniform(0.5).unwrap(),
        Complexity::new(0.2).unwrap(),
        LegExtensions::default(),
    );
    let mut clock = SimClock::new(robot.clone(), Duration::from_millis(10));
    let mut sensed = Sensed::default();
    let mut targets = JointTargets::default();
    let mut run = |n: usize, records: &mut Vec<SampleRecord>| {
        let mut allocating = 0;
        for _ in 0..n {
            let t_s = clock.wait_next_tick();
            let before = allocations();
            tick.sense(t_s, &mut sensed);
            assert!(sensed.bus_error.is_none() && sensed.imu_error.is_none());
            assert!(sensed.servos.iter().all(|s| s.answered));
            gait.targets(t_s, &mut targets);
            tick.write_goals(&targets.joints_rad).unwrap();
            let record = sensed.record.clone();
            allocating += usize::from(allocations() != before);
            records.push(record);
        }
        allocating
    };
    let mut records = Vec::with_capacity(600);
    // Warm-up: buffers reach their steady size.
    run(300, &mut records);
    let allocating = run(300, &mut records);
    assert_eq!(records.len(), 600);
    assert!(records
        .iter()
        .all(|r| r.joint_temperature_c.iter().all(|t| *t > 0.0)));
    assert_eq!(allocating, 0, "ticks that allocated");
}
