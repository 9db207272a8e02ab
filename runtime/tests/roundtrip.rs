//! Every sample type crosses iceoryx2 to a second process (`touchplan-ipc-echo`) and back with
//! every byte intact; a second writer on a single-writer service is refused.

use std::time::Duration;
use touchplan_ipc::*;
use touchplan_runtime::testing::{Guard, Sandbox, until, wait_for_running};
use touchplan_runtime::*;

fn bytes_of<T: Contract>(v: &T) -> &[u8] {
    // SAFETY: contract types are plain old data without implicit padding (tested in layout.rs).
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// A sample whose every byte is a pseudo-random function of `seed` (NaN patterns included: the
/// comparison is bytewise).
fn patterned<T: Contract>(seed: u64) -> T {
    let mut v = T::default();
    // SAFETY: any bit pattern is a valid contract type (integers, floats, arrays thereof).
    let bytes = unsafe {
        std::slice::from_raw_parts_mut((&mut v as *mut T).cast::<u8>(), std::mem::size_of::<T>())
    };
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for b in bytes.iter_mut() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *b = x as u8;
    }
    v
}

fn roundtrip<T: Contract + HasHeader + iceoryx2::prelude::ZeroCopySend + std::fmt::Debug>(
    node: &IoxNode,
    ns: &Namespace,
    topic: Topic<T>,
    seed: u64,
) {
    let ping = Namespace::new(&format!("{ns}/ping")).expect("ns");
    let pong = Namespace::new(&format!("{ns}/pong")).expect("ns");
    let mut publisher = topic.publisher(node, &ping).expect("publisher");
    let subscriber = topic.subscriber(node, &pong, 16).expect("subscriber");
    let sent: T = patterned(seed);
    let got = until(Duration::from_secs(20), || {
        publisher.send_unstamped(sent).expect("send");
        std::thread::sleep(Duration::from_millis(5));
        subscriber.latest().expect("receive")
    })
    .unwrap_or_else(|| panic!("{}: nothing came back", T::TYPE_NAME));
    assert_eq!(
        bytes_of(&got),
        bytes_of(&sent),
        "{}: bytes changed",
        T::TYPE_NAME
    );
}

#[test]
fn every_sample_type_survives_a_round_trip_through_another_process() {
    let sb = Sandbox::new("roundtrip");
    let node = create_node("roundtrip-test", &sb.settings).expect("node");
    let _echo = Guard::spawn(sb.command(env!("CARGO_BIN_EXE_touchplan-ipc-echo")));
    let ns = &sb.namespace;
    roundtrip(&node, ns, topics::CAN_BUS, 1);
    roundtrip(&node, ns, topics::TACTILE, 2);
    roundtrip(&node, ns, topics::CONTACT_FORCE, 3);
    roundtrip(&node, ns, topics::JOINT_STATE, 4);
    roundtrip(&node, ns, topics::JOINT_COMMAND, 5);
    roundtrip(&node, ns, topics::PLANNER_STATUS, 6);
    roundtrip(&node, ns, topics::TASK_GOAL, 7);
    roundtrip(&node, ns, topics::POWER_COMMAND, 8);
    roundtrip(&node, ns, topics::RELAY_STATE, 9);
    roundtrip(&node, ns, topics::PROCESS_DATA_OUT, 10);
    roundtrip(&node, ns, topics::PROCESS_DATA_IN, 11);
    roundtrip(&node, ns, topics::SIM_CONTROL, 12);
    roundtrip(&node, ns, topics::HEARTBEAT, 13);
    roundtrip(&node, ns, topics::ACTIVE_GOAL, 14);
    roundtrip(&node, ns, topics::KEPT_GOAL, 15);
    roundtrip(&node, ns, topics::ROSTER, 16);
    roundtrip(&node, ns, topics::DRIVE_GUARD, 17);
    roundtrip(&node, ns, topics::BRIDGE_STATUS, 18);
    roundtrip(&node, ns, topics::CLOCK, 19);
    roundtrip(&node, ns, topics::CLOCK_ACK, 20);
    assert_eq!(
        registry::TOPICS.len(),
        20,
        "a new topic: add its round trip here"
    );
}

#[test]
fn a_second_joint_command_publisher_is_refused_across_processes() {
    let sb = Sandbox::new("writer");
    let node = create_node("writer-test", &sb.settings).expect("node");
    let _echo = Guard::spawn(sb.command(env!("CARGO_BIN_EXE_touchplan-ipc-echo")));
    // The echo process publishes joint commands on <ns>/pong; wait until it has.
    let pong = Namespace::new(&format!("{}/pong", sb.namespace)).expect("ns");
    wait_for_running(&node, &sb.namespace, &["echo"], Duration::from_secs(20))
        .expect("echo never reported Running");
    let second = topics::JOINT_COMMAND.publisher(&node, &pong);
    assert!(second.is_err(), "a second planner was admitted");
    let msg = format!("{}", second.err().expect("error"));
    assert!(
        msg.contains("planner/joint_command"),
        "error names the service: {msg}"
    );
    // Services that allow several writers still admit one more.
    assert!(topics::SIM_CONTROL.publisher(&node, &pong).is_ok());
}

#[test]
fn a_second_publisher_in_the_same_process_is_refused_too() {
    let sb = Sandbox::new("writer2");
    let node = create_node("writer2-test", &sb.settings).expect("node");
    let _first = topics::JOINT_COMMAND
        .publisher(&node, &sb.namespace)
        .expect("first");
    assert!(
        topics::JOINT_COMMAND
            .publisher(&node, &sb.namespace)
            .is_err()
    );
}
