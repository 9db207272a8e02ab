//! Goals through the one validated path, with an answer (issue "correct under load"): a goal
//! inside the robot's base, one below the mounting plane and one out of reach are refused with
//! their reason code in `planner/status` (`refused_goal_id`, `refusal`) and the arm does not
//! move toward them; a good goal is acknowledged (`goal_id`, state active) and done at its end.

use std::time::Duration;
use touchplan_ipc::*;
use touchplan_tests::{Pipeline, until};

fn goal(id: u64, points: &[[f64; 3]]) -> TaskGoal {
    let mut g = TaskGoal {
        goal_id: id,
        count: points.len() as u32,
        ..Default::default()
    };
    g.waypoints[..points.len()].copy_from_slice(points);
    g
}

#[test]
fn refused_goals_are_answered_with_a_reason_and_move_nothing() {
    let p = Pipeline::up("goals");
    let ns = p.sb.namespace.clone();
    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &ns, 16)
        .expect("status");
    let mut goals = topics::TASK_GOAL.publisher(&p.node, &ns).expect("goals");
    let start =
        until(Duration::from_secs(10), || status.latest().expect("rx")).expect("no planner status");
    let w0 = start.w_d;
    for (id, points, want) in [
        (11, vec![[0.0, 0.0, 0.0]], GoalRefusal::InCollision),
        (12, vec![[0.8, 0.0, -0.2]], GoalRefusal::OutsideWorkspace),
        (13, vec![[9.0, 0.0, 1.0]], GoalRefusal::OutOfReach),
        (
            14,
            vec![[w0[0], w0[1], w0[2] + 0.05], [f64::NAN, 0.0, 1.0]],
            GoalRefusal::NotFinite,
        ),
    ] {
        goals.send(goal(id, &points)).expect("send");
        let s = until(Duration::from_secs(5), || {
            status
                .latest()
                .expect("rx")
                .filter(|s| s.refused_goal_id == id)
        })
        .unwrap_or_else(|| panic!("goal {id} was not answered"));
        assert_eq!(
            GoalRefusal::from_code(s.refusal),
            Some(want),
            "goal {id}: refusal code {}",
            s.refusal
        );
        assert_ne!(s.goal_id, id, "goal {id} was accepted");
        // Nothing moved toward it: the desired position stays where it was.
        std::thread::sleep(Duration::from_millis(300));
        let now = status.latest().expect("rx").expect("status");
        let moved = (0..3)
            .map(|i| (now.w_d[i] - w0[i]).abs())
            .fold(0.0, f64::max);
        assert!(
            moved < 1e-9,
            "goal {id}: w_d moved {moved} m toward a refused goal"
        );
        eprintln!(
            "goal {id} refused: {} (refused so far: {})",
            GoalRefusal::from_code(s.refusal).map_or("?", GoalRefusal::as_str),
            s.refused_goals
        );
    }
    // A good goal: acknowledged, then done at its end point.
    let end = [w0[0], w0[1], w0[2] + 0.03];
    let mut g = goal(21, &[end]);
    g.max_speed = 0.05;
    goals.send(g).expect("send");
    until(Duration::from_secs(5), || {
        status
            .latest()
            .expect("rx")
            .filter(|s| s.goal_id == 21 && s.goal_state == GoalState::Active as u32)
    })
    .expect("the good goal was not acknowledged");
    let done = until(Duration::from_secs(20), || {
        status.latest().expect("rx").filter(|s| {
            s.goal_id == 21 && s.goal_state == GoalState::Done as u32 && s.task_error < 1e-3
        })
    })
    .expect("the good goal did not complete");
    let err = (0..3)
        .map(|i| (done.w[i] - end[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 2e-3, "the tip is {err} m from the goal's end");
    assert_eq!(done.goal_reached, 1);
    assert_eq!(done.goal_progress, 1.0);
    drop((status, goals));
    eprintln!("{}", p.stop().summary());
}
