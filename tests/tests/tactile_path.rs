//! The tactile path end to end: sim + ethercat (sim backend) + tactile + filter as real
//! processes. Loading the simulated cover with a known force gives the expected filtered contact
//! force; removing it gives no contact; stopping the CAN bus gives STALE, never an old force.

use nalgebra::{UnitQuaternion, Vector3};
use std::time::Duration;
use touchplan_ipc::*;
use touchplan_tests::{Sandbox, until};

fn start_tactile_path(sb: &mut Sandbox) {
    let mut sim = sb.command("touchplan-sim");
    sim.args(["--power", "always-on", "--seed", "7"]);
    sb.spawn("sim", sim);
    sb.spawn("ethercat", sb.command("touchplan-ethercat"));
    let mut tactile = sb.command("touchplan-tactile");
    tactile.args(["--source", "sim"]);
    sb.spawn("tactile", tactile);
    sb.spawn("filter", sb.command("touchplan-filter"));
}

fn newest_contact(sub: &Subscriber<ContactForce>) -> Option<ContactForce> {
    sub.latest().expect("receive")
}

#[test]
fn a_known_cover_force_comes_out_of_the_filter() {
    let mut sb = Sandbox::new("tactile");
    start_tactile_path(&mut sb);
    let node = sb.node("test");
    let contacts = topics::CONTACT_FORCE
        .subscriber(&node, &sb.namespace, 16)
        .expect("sub");
    let tactile = topics::TACTILE
        .subscriber(&node, &sb.namespace, 16)
        .expect("sub");
    let mut control = topics::SIM_CONTROL
        .publisher(&node, &sb.namespace)
        .expect("pub");

    // The pipeline runs: contact forces of consecutive cycles arrive, unloaded = no contact.
    let first = until(Duration::from_secs(60), || {
        newest_contact(&contacts).filter(|c| c.contacts[0].flags & Contact::VALID != 0)
    })
    .expect("no valid ContactForce from the pipeline");
    assert!(
        Vector3::from(first.contacts[0].force_p).norm() < 1e-9,
        "unloaded cover in contact: {first:?}"
    );

    // A force on the cover at the contact point, with components on every module axis (so a
    // wrong orientation in the gravity compensation or the world transform shows).
    let f_module = Vector3::new(3.0, -6.0, 4.0);
    let mut cmd = SimControl {
        op: SimControl::COVER_FORCE,
        target: 0,
        ..Default::default()
    };
    cmd.value[..3].copy_from_slice(f_module.as_slice());
    control.send(cmd).expect("send");

    // After the filter settles (order-8 Butterworth at 10 Hz: ~0.3 s), F_sen is the applied
    // force in the world frame and F_p is reduced by the threshold (eq. (35), F_th = 2 N).
    std::thread::sleep(Duration::from_millis(1200));
    let sample =
        until(Duration::from_secs(5), || tactile.latest().expect("rx")).expect("tactile sample");
    let q = sample.orientation;
    let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    let expected_world = rot * f_module;
    let c = until(Duration::from_secs(5), || newest_contact(&contacts)).expect("contact");
    let c0 = c.contacts[0];
    assert!(
        c0.flags & Contact::VALID != 0 && c0.flags & Contact::IN_CONTACT != 0,
        "{c0:?}"
    );
    let f_sen = Vector3::from(c0.force_sen);
    let f_p = Vector3::from(c0.force_p);
    eprintln!("applied (world) {expected_world:?}, F_sen {f_sen:?}, F_p {f_p:?}");
    assert!(
        (f_sen - expected_world).norm() < 0.5,
        "F_sen {f_sen:?} vs {expected_world:?}"
    );
    assert!(
        (f_p.norm() - (8.0 - 2.0)).abs() < 0.5,
        "|F_p| = {}",
        f_p.norm()
    );
    assert!(f_p.normalize().dot(&expected_world.normalize()) > 0.99);

    // Unloaded again: the force decays to no contact.
    control
        .send(SimControl {
            op: SimControl::CLEAR_COVER_FORCE,
            ..Default::default()
        })
        .expect("send");
    std::thread::sleep(Duration::from_millis(1200));
    let c = until(Duration::from_secs(5), || newest_contact(&contacts)).expect("contact");
    assert!(
        Vector3::from(c.contacts[0].force_p).norm() < 1e-6,
        "{:?}",
        c.contacts[0]
    );

    // A silent CAN bus: STALE, zero forces (never the old force as a new one).
    let mut stall = SimControl {
        op: SimControl::CAN_STALL,
        ..Default::default()
    };
    stall.value[0] = 1.0;
    control.send(cmd).expect("load again");
    std::thread::sleep(Duration::from_millis(600));
    control.send(stall).expect("stall");
    let stale = until(Duration::from_secs(5), || {
        newest_contact(&contacts).filter(|c| c.contacts[0].flags & Contact::STALE != 0)
    })
    .expect("no STALE contact after the bus went silent");
    assert_eq!(stale.contacts[0].force_p, [0.0; 3]);
    assert_eq!(stale.contacts[0].force_sen, [0.0; 3]);
}
