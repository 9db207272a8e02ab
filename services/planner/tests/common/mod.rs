//! Shared test fixtures: the default model, a test configuration with nullspace authority at
//! link 4, and a simulated elastic plane obstacle (F = c * penetration along the normal).
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use touchplan_kinematics::{Chain, JointVector, LinkRef};
use touchplan_planner::rmrc::{Damping, Resolved};
use touchplan_planner::{
    ContactState, Planner, PlannerConfig, PlannerInput, PlannerOutput, active_mask,
};

pub fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config")
}

pub fn chain() -> Chain {
    Chain::from_urdf_file(
        &config_dir().join("robot/crops9.urdf"),
        "base_link",
        "tool0",
    )
    .unwrap()
}

/// A configuration of the 9-DOF stand-in where the nullspace can move link 4's centre well
/// along one direction (k_n ~ 0.22 m^2) and the tip is far from singular (found by a random
/// search over the joint ranges).
pub fn q_test() -> JointVector {
    let v = [
        0.5582, 1.5920, -0.3285, 1.2596, 1.1699, -1.1268, -0.7600, 0.3590, -0.9170,
    ];
    let mut q = JointVector::zeros();
    for (i, x) in v.iter().enumerate() {
        q[i] = *x;
    }
    q
}

pub fn link4(chain: &Chain) -> LinkRef {
    chain.link("tactile_link4").unwrap()
}

/// At `q`: (unit direction with the largest k_n, that k_n, unit end-effector direction that
/// moves link 4 fastest along that direction, the coupling speed).
pub fn nullspace_geometry(
    chain: &Chain,
    q: &JointVector,
) -> (Vector3<f64>, f64, Vector3<f64>, f64) {
    let f = chain.forward(q);
    let jw = f.jacobian(&chain.tip(), &Vector3::zeros());
    let jp = f.jacobian(&link4(chain), &Vector3::zeros());
    let r = Resolved::new(&jw, &active_mask(chain.dof()), &Damping::default()).unwrap();
    let m: Matrix3<f64> = jp * r.nullspace() * jp.transpose();
    let e = m.symmetric_eigen();
    let i = e.eigenvalues.imax();
    let n = e.eigenvectors.column(i).into_owned();
    let c = (jp * r.pinv()).transpose() * n;
    (n, e.eigenvalues[i], c.normalize(), c.norm())
}

/// An elastic half-space: surface through `p0`, outward normal `n` (pointing from the obstacle
/// to the free side), stiffness `c`.
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    pub p0: Vector3<f64>,
    pub n: Vector3<f64>,
    pub c: f64,
}

impl Plane {
    /// The force on a point (from the obstacle into the cover, i.e. along `n`).
    pub fn force(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let pen = -(p - self.p0).dot(&self.n);
        if pen > 0.0 {
            self.n * (self.c * pen)
        } else {
            Vector3::zeros()
        }
    }
}

/// The closed loop: planner -> ideal velocity-controlled joints (q += q_dot dt) -> plane.
pub struct Sim {
    pub planner: Planner,
    pub chain: Chain,
    pub link: LinkRef,
    pub q: JointVector,
    pub q_dot: JointVector,
    pub planes: Vec<(usize, LinkRef, Plane)>,
    /// `Some(F_th)`: the obstacle's raw force goes through eq. (35) first
    /// (`touchplan_filter::threshold`, as the filter stage does); `None`: used as `F_p` as is.
    pub filter_threshold: Option<f64>,
    pub dt: f64,
    pub t: f64,
    pub input: PlannerInput,
}

pub struct Record {
    pub t: f64,
    /// raw force magnitude at slot 0 (before any threshold)
    pub force: f64,
    pub out: PlannerOutput,
}

impl Sim {
    pub fn new(config: &PlannerConfig, q: JointVector) -> Self {
        let chain = chain();
        let link = link4(&chain);
        let mut planner = Planner::new(chain.clone(), config).unwrap();
        planner.start_from(&q, &JointVector::zeros());
        let input = planner.input_template();
        Self {
            planner,
            chain,
            link,
            q,
            q_dot: JointVector::zeros(),
            planes: Vec::new(),
            filter_threshold: None,
            dt: 1e-3,
            t: 0.0,
            input,
        }
    }

    /// Adds an obstacle acting on contact slot `slot` at frame `link`.
    pub fn add_plane(&mut self, slot: usize, link: LinkRef, plane: Plane) {
        self.input.contacts[slot].link = link;
        self.input.contacts[slot].point = Vector3::zeros();
        self.planes.push((slot, link, plane));
    }

    pub fn contact_point(&self, link: &LinkRef) -> Vector3<f64> {
        self.chain.forward(&self.q).point(link, &Vector3::zeros())
    }

    pub fn step(&mut self) -> Record {
        let frames = self.chain.forward(&self.q);
        let mut force0 = 0.0;
        for (slot, link, plane) in &self.planes {
            let f = plane.force(&frames.point(link, &Vector3::zeros()));
            let c = &mut self.input.contacts[*slot];
            c.force = match self.filter_threshold {
                Some(f_th) => touchplan_filter::threshold(f, f_th),
                None => f,
            };
            c.state = ContactState::Fresh;
            if *slot == 0 {
                force0 = f.norm();
            }
        }
        self.input.dt = self.dt;
        self.input.q = self.q;
        self.input.q_dot = self.q_dot;
        let out = self.planner.step(&self.input);
        assert!(out.status.fault.is_none(), "fault {:?}", out.status.fault);
        self.q += out.q_dot * self.dt;
        self.q_dot = out.q_dot;
        let rec = Record {
            t: self.t,
            force: force0,
            out,
        };
        self.t += self.dt;
        rec
    }

    pub fn run(&mut self, seconds: f64) -> Vec<Record> {
        let n = (seconds / self.dt).round() as usize;
        (0..n).map(|_| self.step()).collect()
    }
}

/// The default config with the joint-limit cost off (a superposed dynamics the controller
/// design leaves out, section IV-C) and the URDF velocity scaling off.
pub fn clean_config(kind: &str) -> PlannerConfig {
    let mut c =
        PlannerConfig::from_toml_str(&format!("controller = \"{kind}\"\n"), "test").unwrap();
    c.costs.epsilon_lim = 0.0;
    c.safety.scale_to_velocity_limits = false;
    c
}
