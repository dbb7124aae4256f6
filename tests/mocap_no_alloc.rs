//! Reading motion capture frames allocates nothing in the steady state: the robot's NatNet
//! client polled each tick against the emulated Motive server (loopback UDP, multicast and
//! unicast), counted by a wrapping global allocator on the client's thread only.
mod common;

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use dyret::config::{MocapConfig, MocapTransport};
use dyret::mocap::{ClientState, NatNetClient};
use dyret_sim::clock::SimTime;
use dyret_sim::mocap::server::{FrameDestination, MotiveServer};
use dyret_sim::mocap::{MotiveConfig, MotiveEmulator};
use dyret_sim::MocapConditions;

use common::counting_alloc::{allocations, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn a_steady_stream_of_frames_is_read_without_allocating() {
    for transport in [MocapTransport::Multicast, MocapTransport::Unicast] {
        let config = MocapConfig {
            enabled: true,
            command_port: free_port(),
            data_port: free_port(),
            transport,
            ..MocapConfig::default()
        };
        let emulator_config = MotiveConfig {
            multicast: transport == MocapTransport::Multicast,
            data_port: config.data_port,
            ..MotiveConfig::default()
        };
        let mut emulator = MotiveEmulator::new(emulator_config);
        let destination = match transport {
            MocapTransport::Multicast => FrameDestination::Multicast {
                group: config.multicast_group,
                port: config.data_port,
            },
            MocapTransport::Unicast => FrameDestination::Unicast,
        };
        let server = MotiveServer::start(
            SocketAddr::new(config.server_address, config.command_port),
            destination,
            emulator.server_info(),
            emulator.model_defs(),
        )
        .unwrap();
        let mut client = NatNetClient::open(&config).unwrap();
        assert!(client.poll_until_streaming(0.0, 0.01, Duration::from_secs(5)));
        assert_eq!(client.state(), ClientState::Streaming);
        let body = Some(([0.1f32, 0.4, -0.2], [0.0f32, 0.0, 0.0, 1.0]));
        let mut tick = |client: &mut NatNetClient, k: u64| {
            let now = SimTime(k * 10_000_000);
            let last = emulator.step(now, body, MocapConditions::default(), &mut |b, _| {
                server.send(b)
            });
            let frame = last.expect("a frame per tick");
            let before = allocations();
            let arrived = client.poll_until_frame(now.as_secs_f64(), frame, Duration::from_secs(2));
            let after = allocations();
            assert!(arrived, "frame {frame} did not arrive");
            after - before
        };
        // Warm up (the first frames, a keep-alive, the rate window).
        for k in 0..300 {
            tick(&mut client, k);
        }
        let allocated: usize = (300..1300).map(|k| tick(&mut client, k)).sum();
        assert_eq!(
            allocated, 0,
            "{transport:?}: {allocated} allocations in 1000 frames"
        );
        let h = client.health(13.0);
        assert_eq!(h.frames, 1300, "{h:?}");
        assert_eq!(h.dropped_frames, 0);
        assert!(h.tracked);
    }
}
