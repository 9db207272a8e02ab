//! `/scene`: what the numbers mean, drawn in the 3D panel as one `foxglove.SceneUpdate` (JSON),
//! world frame = the chain's base link:
//!
//! - the contact force of each contact module as an arrow at its contact point (the point is
//!   in the module's frame, [`crate::ViewBuilder::contact_frames`]; the force `F_sen` in the
//!   world frame, 2 cm per newton), hidden below 0.05 N;
//! - the task line from the tip `w` to the desired position `w_d` (red) and the active goal's
//!   way-points as spheres joined by a line from the tip (green; done ones grey);
//! - the planner's controller, goal state and progress and the relay's power as text above the
//!   tip.
//!
//! Built in the view's receiving thread from the newest sample of each topic.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde_json::{Value, json};
use touchplan_ipc::names::{CONTROLLER_KIND, GOAL_STATE, RELAY_REASON};
use touchplan_ipc::{ActiveGoal, ContactForce, GoalState, JointState, PlannerStatus, RelayState};
use touchplan_kinematics::{Chain, LinkRef};

/// The scene topic.
pub const TOPIC: &str = "/scene";
/// The schema name Foxglove draws.
pub const SCHEMA_NAME: &str = "foxglove.SceneUpdate";
/// Arrow length per newton (m/N).
pub const ARROW_M_PER_N: f64 = 0.02;
/// Forces below this are not drawn (N).
pub const MIN_FORCE_N: f64 = 0.05;

/// The schema advertised for `/scene` (Foxglove knows the type by its name; this names the
/// fields for other clients).
pub fn schema() -> Value {
    json!({
        "title": SCHEMA_NAME,
        "description": "Contact force arrows, task line, goal way-points and status text \
                        (touchplan-view)",
        "type": "object",
        "properties": {
            "deletions": {"type": "array"},
            "entities": {"type": "array", "description": "foxglove.SceneEntity, frame base_link"}
        }
    })
}

/// The newest samples the scene is drawn from.
pub struct Scene {
    chain: Chain,
    /// Module `i`'s frame.
    modules: Vec<Option<LinkRef>>,
    joints: Option<JointState>,
    contact: Option<ContactForce>,
    relay: Option<RelayState>,
    goal: Option<ActiveGoal>,
}

fn xyz(v: &Vector3<f64>) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn pose(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Value {
    json!({"position": xyz(p), "orientation": {"x": q.i, "y": q.j, "z": q.k, "w": q.w}})
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn line(points: &[Vector3<f64>], c: Value) -> Value {
    json!({
        "type": 0, // LINE_STRIP
        "pose": pose(&Vector3::zeros(), &UnitQuaternion::identity()),
        "thickness": 0.004,
        "scale_invariant": false,
        "points": points.iter().map(xyz).collect::<Vec<_>>(),
        "color": c,
        "colors": [],
        "indices": []
    })
}

/// The orientation whose x axis points along `dir` (an arrow's pose; `dir` non-zero).
pub fn arrow_orientation(dir: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), dir).unwrap_or_else(|| {
        // Exactly opposite x: half a turn about z.
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

impl Scene {
    /// For `chain`, contact module `i` in frame `module_frames[i]` (unknown names: no arrow).
    pub fn new(chain: Chain, module_frames: &[String]) -> Self {
        let modules = module_frames.iter().map(|n| chain.link(n)).collect();
        Self {
            chain,
            modules,
            joints: None,
            contact: None,
            relay: None,
            goal: None,
        }
    }

    /// Keeps the newest joint state.
    pub fn joints(&mut self, js: JointState) {
        self.joints = Some(js);
    }
    /// Keeps the newest contact forces.
    pub fn contact(&mut self, c: ContactForce) {
        self.contact = Some(c);
    }
    /// Keeps the newest relay state.
    pub fn relay(&mut self, r: RelayState) {
        self.relay = Some(r);
    }
    /// Keeps the newest active goal (by `handled_t_ns`, then `reached`: the planner's and the
    /// supervisor's copies of one goal may come in either order).
    pub fn goal(&mut self, g: ActiveGoal) {
        let key = |g: &ActiveGoal| (g.handled_t_ns, g.reached, g.state);
        if self.goal.as_ref().is_none_or(|old| key(&g) >= key(old)) {
            self.goal = Some(g);
        }
    }

    /// Where module `i`'s contact point is (world) with the newest joint state.
    fn module_pose(&self, i: usize) -> Option<Isometry3<f64>> {
        let link = self.modules.get(i).copied().flatten()?;
        let js = self.joints.as_ref()?;
        let n = (js.count as usize).min(js.position.len());
        let q = self.chain.joint_vector(&js.position[..n])?;
        Some(self.chain.forward(&q).isometry(&link))
    }

    /// The contact arrows (world frame): `(start, force)` per drawn contact.
    pub fn arrows(&self) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let Some(c) = &self.contact else {
            return Vec::new();
        };
        let n = (c.count as usize).min(c.contacts.len());
        c.contacts[..n]
            .iter()
            .filter_map(|ct| {
                let f = Vector3::from(ct.force_sen);
                if !(f.iter().all(|v| v.is_finite()) && f.norm() >= MIN_FORCE_N) {
                    return None;
                }
                let frame = self.module_pose(ct.module as usize)?;
                let p = frame * Point3::from(ct.contact_point);
                p.coords
                    .iter()
                    .all(|v| v.is_finite())
                    .then_some((p.coords, f))
            })
            .collect()
    }

    /// The status text of `s`.
    pub fn text(&self, s: &PlannerStatus) -> String {
        let name = |n: &touchplan_ipc::names::Names, c: u32| {
            n.name_of(i64::from(c)).unwrap_or("?").to_string()
        };
        let mut t = format!(
            "{} | goal {}",
            name(&CONTROLLER_KIND, s.controller),
            name(&GOAL_STATE, s.goal_state)
        );
        if s.goal_state == GoalState::Active as u32 {
            t.push_str(&format!(" {:.0}%", 100.0 * s.goal_progress));
        }
        t.push_str(&format!(" | error {:.1} mm", 1000.0 * s.task_error));
        if let Some(r) = &self.relay {
            if r.energized == 1 {
                t.push_str(" | power on");
            } else {
                t.push_str(&format!(" | power off ({})", name(&RELAY_REASON, r.reason)));
            }
        }
        t
    }

    /// The scene at planner status `s`, stamped `wall_ns`.
    pub fn update(&self, s: &PlannerStatus, wall_ns: u64) -> Value {
        let stamp = json!({"sec": wall_ns / 1_000_000_000, "nsec": wall_ns % 1_000_000_000});
        let w = Vector3::from(s.w);
        let w_d = Vector3::from(s.w_d);
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        let entity = |id: &str, extra: Value| {
            let mut e = json!({
                "timestamp": stamp,
                "frame_id": self.chain.base_name(),
                "id": id,
                "lifetime": {"sec": 1, "nsec": 0},
                "frame_locked": false,
                "metadata": [],
                "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
                "lines": [], "triangles": [], "texts": [], "models": []
            });
            if let (Some(m), Some(x)) = (e.as_object_mut(), extra.as_object()) {
                for (k, v) in x {
                    m.insert(k.clone(), v.clone());
                }
            }
            e
        };
        let mut entities = Vec::new();
        let arrows: Vec<Value> = self
            .arrows()
            .iter()
            .map(|(p, f)| {
                let len = ARROW_M_PER_N * f.norm();
                json!({
                    "pose": pose(p, &arrow_orientation(f)),
                    "shaft_length": 0.7 * len,
                    "shaft_diameter": 0.008,
                    "head_length": 0.3 * len,
                    "head_diameter": 0.02,
                    "color": color(1.0, 0.6, 0.0, 1.0)
                })
            })
            .collect();
        entities.push(entity("contact_force", json!({"arrows": arrows})));
        if finite(&w) && finite(&w_d) {
            entities.push(entity(
                "task",
                json!({"lines": [line(&[w, w_d], color(1.0, 0.2, 0.2, 1.0))]}),
            ));
            let above = w + Vector3::new(0.0, 0.0, 0.12);
            entities.push(entity(
                "status",
                json!({"texts": [{
                    "pose": pose(&above, &UnitQuaternion::identity()),
                    "billboard": true,
                    "font_size": 14.0,
                    "scale_invariant": true,
                    "color": color(1.0, 1.0, 1.0, 1.0),
                    "text": self.text(s)
                }]}),
            ));
        }
        if let Some(g) = &self.goal
            && g.state == GoalState::Active as u32
        {
            let n = (g.goal.count as usize).min(g.goal.waypoints.len());
            let reached = (g.reached as usize).min(n);
            let pts: Vec<Vector3<f64>> = g.goal.waypoints[..n]
                .iter()
                .map(|p| Vector3::from(*p))
                .filter(finite)
                .collect();
            let spheres: Vec<Value> = pts
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let c = if i < reached {
                        color(0.6, 0.6, 0.6, 0.8)
                    } else {
                        color(0.2, 0.9, 0.3, 0.9)
                    };
                    json!({
                        "pose": pose(p, &UnitQuaternion::identity()),
                        "size": {"x": 0.02, "y": 0.02, "z": 0.02},
                        "color": c
                    })
                })
                .collect();
            let mut path = vec![w];
            path.extend(pts.iter().skip(reached));
            entities.push(entity(
                "goal",
                json!({
                    "spheres": spheres,
                    "lines": [line(&path, color(0.2, 0.9, 0.3, 0.8))]
                }),
            ));
        }
        json!({"deletions": [], "entities": entities})
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use touchplan_ipc::Contact;

    fn chain() -> Chain {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/robot/crops9.urdf"
        );
        let xml = std::fs::read_to_string(path).expect("urdf");
        Chain::from_urdf_str(&xml, "base_link", "tool0").expect("chain")
    }

    #[test]
    fn arrows_point_along_the_force_from_the_contact_point_in_the_world() {
        let chain = chain();
        let mut scene = Scene::new(chain.clone(), &["tactile_link4".to_string()]);
        let mut js = JointState {
            count: chain.dof() as u32,
            ..Default::default()
        };
        js.position[1] = 0.4;
        js.position[3] = -0.3;
        scene.joints(js);
        let mut c = ContactForce {
            count: 2,
            ..Default::default()
        };
        c.contacts[0] = Contact {
            module: 0,
            force_sen: [0.0, 3.0, -4.0],
            contact_point: [0.05, 0.0, 0.05],
            ..Default::default()
        };
        // Below the drawing threshold: no arrow.
        c.contacts[1] = Contact {
            module: 0,
            force_sen: [0.01, 0.0, 0.0],
            ..Default::default()
        };
        scene.contact(c);
        let arrows = scene.arrows();
        assert_eq!(arrows.len(), 1);
        let (start, f) = arrows[0];
        // The oracle: the module frame by the kinematics' own point function.
        let q = chain.joint_vector(&js.position[..chain.dof()]).expect("q");
        let frames = chain.forward(&q);
        let link = chain.link("tactile_link4").expect("module frame");
        let want = frames.point(&link, &Vector3::new(0.05, 0.0, 0.05));
        assert!((start - want).norm() < 1e-12, "{start} != {want}");
        // The pose's x axis is the force's direction.
        let x = arrow_orientation(&f) * Vector3::x();
        assert!((x - f.normalize()).norm() < 1e-12);
        let back = arrow_orientation(&Vector3::new(-2.0, 0.0, 0.0)) * Vector3::x();
        assert!((back + Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn the_update_has_the_task_line_goal_and_text_with_names() {
        let mut scene = Scene::new(chain(), &[]);
        let mut g = ActiveGoal {
            state: GoalState::Active as u32,
            reached: 1,
            ..Default::default()
        };
        g.goal.count = 2;
        g.goal.waypoints[0] = [0.5, 0.0, 1.0];
        g.goal.waypoints[1] = [0.5, 0.1, 1.0];
        scene.goal(g);
        scene.relay(RelayState {
            energized: 1,
            ..Default::default()
        });
        let s = PlannerStatus {
            w: [0.5, 0.05, 1.0],
            w_d: [0.5, 0.06, 1.0],
            goal_state: GoalState::Active as u32,
            goal_progress: 0.5,
            task_error: 0.01,
            ..Default::default()
        };
        let v = scene.update(&s, 2_000_000_001);
        let ents = v["entities"].as_array().expect("entities");
        let by_id = |id: &str| {
            ents.iter()
                .find(|e| e["id"] == id)
                .unwrap_or_else(|| panic!("no {id} in {v}"))
        };
        assert_eq!(by_id("contact_force")["arrows"], json!([]));
        let task = &by_id("task")["lines"][0]["points"];
        assert_eq!(
            (task[0]["y"].as_f64(), task[1]["y"].as_f64()),
            (Some(0.05), Some(0.06))
        );
        let goal = by_id("goal");
        assert_eq!(goal["spheres"].as_array().map(Vec::len), Some(2));
        // From the tip to the way-points not reached yet.
        assert_eq!(goal["lines"][0]["points"].as_array().map(Vec::len), Some(2));
        let text = by_id("status")["texts"][0]["text"].as_str().expect("text");
        assert!(
            text.contains("goal active 50%")
                && text.contains("10.0 mm")
                && text.contains("power on"),
            "{text}"
        );
        assert_eq!(by_id("status")["timestamp"]["nsec"], 1);
        assert_eq!(by_id("status")["frame_id"], "base_link");
    }

    #[test]
    fn an_older_copy_of_the_goal_does_not_replace_a_newer_one() {
        let mut scene = Scene::new(chain(), &[]);
        let g = |t: u64, reached: u32| ActiveGoal {
            state: GoalState::Active as u32,
            handled_t_ns: t,
            reached,
            ..Default::default()
        };
        scene.goal(g(10, 1));
        scene.goal(g(10, 0)); // the supervisor's copy from before the way-point
        assert_eq!(scene.goal.as_ref().map(|g| g.reached), Some(1));
        scene.goal(g(20, 0)); // a new goal
        assert_eq!(scene.goal.as_ref().map(|g| g.handled_t_ns), Some(20));
    }
}
