//! The run as a 3D scene for Foxglove: each robot (base, wheels, arm, grasp pin, label), the
//! payload, the obstacles and the wall as `foxglove_msgs/msg/SceneUpdate` on `/scene`, and a
//! frame per base and for the payload on `/tf`, computed from the record's rows by its writer
//! thread (never the loop) at [`SCENE_RATE`].

use crate::Scenario;
use cohort_plant::hosted::PlantModel;
use cohort_record::foxglove::{self, Entity, PlanarPose, Primitive, Shape, Transform};
use cohort_record::DerivedChannel;

/// Scene updates per second of tick time: smooth to the eye, small on disk.
pub const SCENE_RATE: f64 = 30.0;

const PALETTE: [[f64; 4]; 6] = [
    [0.12, 0.47, 0.71, 1.0],
    [1.0, 0.5, 0.05, 1.0],
    [0.17, 0.63, 0.17, 1.0],
    [0.84, 0.15, 0.16, 1.0],
    [0.58, 0.4, 0.74, 1.0],
    [0.55, 0.34, 0.29, 1.0],
];
const GREY: [f64; 4] = [0.5, 0.5, 0.5, 0.6];
const OBSTACLE: [f64; 4] = [0.8, 0.1, 0.1, 0.5];
const ZONE: [f64; 4] = [0.8, 0.1, 0.1, 0.12];
const PAYLOAD: [f64; 4] = [0.9, 0.75, 0.1, 0.9];

/// Where a robot's values are in a row, and its fixed dimensions.
#[derive(Debug, Clone)]
enum Robot {
    Wmm {
        x: usize,
        y: usize,
        phi: usize,
        theta1: usize,
        shoulder: [usize; 2],
        axle: [usize; 2],
        ee: [usize; 2],
        half_track: f64,
        wheel: f64,
        length: f64,
        l1: f64,
    },
    Unicycle {
        x: usize,
        y: usize,
        phi: usize,
    },
    Arm {
        q1: usize,
        ee: [usize; 2],
        base: [f64; 2],
        l1: f64,
    },
}

/// The payload's columns `x, y, psi`, its grasp points (payload frame) and disc radius.
#[derive(Debug, Clone)]
struct Payload {
    cols: [usize; 3],
    grasp: Vec<[f64; 2]>,
    disc: Option<f64>,
}

#[derive(Debug, Clone)]
struct Layout {
    robots: Vec<Robot>,
    payload: Option<Payload>,
    /// Obstacles: centre, avoidance and detection radii.
    obstacles: Vec<([f64; 2], f64, f64)>,
    wall: Option<f64>,
}

/// Which of the two channels.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Scene,
    Frames,
}

/// One of the scene's channels, ready for the record writer.
pub struct SceneChannel {
    layout: Layout,
    kind: Kind,
    entities: Vec<Entity>,
    frames: Vec<Transform>,
}

/// The two scene channels of `scenario` (`/scene`, `/tf`), or none if its plant cannot be built.
pub fn channels(scenario: &Scenario) -> Vec<Box<dyn DerivedChannel>> {
    let Some(layout) = layout(scenario) else { return Vec::new() };
    [Kind::Scene, Kind::Frames]
        .into_iter()
        .map(|kind| {
            Box::new(SceneChannel { layout: layout.clone(), kind, entities: Vec::new(), frames: Vec::new() }) as Box<dyn DerivedChannel>
        })
        .collect()
}

fn layout(scenario: &Scenario) -> Option<Layout> {
    let names: Vec<String> = crate::recorder::columns(scenario).into_iter().map(|c| c.name).collect();
    let at = |n: &str| names.iter().position(|c| c == n);
    let xy = |n: &str| Some([at(&format!("{n}.x"))?, at(&format!("{n}.y"))?]);
    let (plant, _) = scenario.build_plant().ok()?;
    let n = scenario.spec.agents.len();
    let mut robots = Vec::new();
    let mut payload = None;
    match &plant {
        PlantModel::Collective { plant, .. } => {
            for (i, p) in plant.config().agents.iter().enumerate() {
                let a = format!("agent{i}");
                robots.push(Robot::Wmm {
                    x: at(&format!("{a}.x"))?,
                    y: at(&format!("{a}.y"))?,
                    phi: at(&format!("{a}.phi"))?,
                    theta1: at(&format!("{a}.theta1"))?,
                    shoulder: xy(&format!("{a}.shoulder"))?,
                    axle: xy(&format!("{a}.axle"))?,
                    ee: xy(&format!("{a}.ee"))?,
                    half_track: p.b,
                    wheel: p.r,
                    length: p.d + p.l_a,
                    l1: p.links.l_1,
                });
            }
            if let Some(pp) = &plant.config().payload {
                let cols = [at("payload.x")?, at("payload.y")?, at("payload.psi")?];
                let disc = scenario.spec.plant.payload.as_ref().and_then(|p| p.disc);
                payload = Some(Payload { cols, grasp: pp.grasp.iter().map(|g| [g.x, g.y]).collect(), disc });
            }
        }
        PlantModel::Unicycles { .. } => {
            for i in 0..n {
                let a = format!("agent{i}");
                robots.push(Robot::Unicycle { x: at(&format!("{a}.x"))?, y: at(&format!("{a}.y"))?, phi: at(&format!("{a}.phi"))? });
            }
        }
        PlantModel::Arm { arm, .. } => {
            let b = arm.base();
            robots.push(Robot::Arm { q1: at("agent0.q1")?, ee: xy("agent0.ee")?, base: [b.x, b.y], l1: arm.params().links.l_1 });
        }
    }
    let obstacles = scenario.spec.obstacles.iter().map(|o| (o.centre, o.avoidance, o.detection)).collect();
    let wall = scenario.spec.plant.wall.as_ref().map(|w| w.x_w);
    Some(Layout { robots, payload, obstacles, wall })
}

fn prim(pose: PlanarPose, colour: [f64; 4], shape: Shape) -> Primitive {
    Primitive { pose, colour, shape }
}

impl Layout {
    /// Every entity at `row`.
    fn entities(&self, row: &[f64], out: &mut Vec<Entity>) {
        out.clear();
        let v = |i: usize| row.get(i).copied().unwrap_or(f64::NAN);
        for (i, r) in self.robots.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let mut e = Entity { id: format!("agent{i}"), primitives: Vec::new() };
            let label = |at: [f64; 2], z: f64| {
                prim(PlanarPose::at(at[0], at[1], z, 0.0), [1.0, 1.0, 1.0, 1.0], Shape::Text(format!("agent{i}"), 0.08))
            };
            match *r {
                Robot::Wmm { x, y, phi, theta1, shoulder, axle, ee, half_track, wheel, length, l1 } => {
                    let (phi, th1) = (v(phi), v(theta1));
                    let (sh, ax, ee) = ([v(shoulder[0]), v(shoulder[1])], [v(axle[0]), v(axle[1])], [v(ee[0]), v(ee[1])]);
                    let mid = [(sh[0] + ax[0]) / 2.0, (sh[1] + ax[1]) / 2.0];
                    let top = 2.0 * wheel + 0.05;
                    e.primitives.push(prim(
                        PlanarPose::at(mid[0], mid[1], wheel + 0.025, phi),
                        colour,
                        Shape::Cube([length + 0.1, 2.0 * half_track - 0.04, 0.1]),
                    ));
                    let (s, c) = phi.sin_cos();
                    for side in [-1.0, 1.0] {
                        let w = [ax[0] - s * side * half_track, ax[1] + c * side * half_track];
                        e.primitives.push(prim(
                            PlanarPose::at(w[0], w[1], wheel, phi),
                            GREY,
                            Shape::Cube([2.0 * wheel, 0.02, 2.0 * wheel]),
                        ));
                    }
                    let elbow = [sh[0] + l1 * (phi + th1).cos(), sh[1] + l1 * (phi + th1).sin()];
                    let arm = vec![[sh[0], sh[1], top], [elbow[0], elbow[1], top], [ee[0], ee[1], top]];
                    e.primitives.push(prim(PlanarPose::default(), colour, Shape::Line(arm, 0.02)));
                    e.primitives.push(prim(PlanarPose::at(ee[0], ee[1], top, 0.0), [0.1, 0.1, 0.1, 1.0], Shape::Sphere([0.04; 3])));
                    e.primitives.push(label([v(x), v(y)], top + 0.15));
                }
                Robot::Unicycle { x, y, phi } => {
                    let (x, y, phi) = (v(x), v(y), v(phi));
                    e.primitives.push(prim(PlanarPose::at(x, y, 0.05, phi), colour, Shape::Cylinder([0.2, 0.2, 0.1])));
                    let nose = vec![[x, y, 0.11], [x + 0.15 * phi.cos(), y + 0.15 * phi.sin(), 0.11]];
                    e.primitives.push(prim(PlanarPose::default(), [0.1, 0.1, 0.1, 1.0], Shape::Line(nose, 0.02)));
                    e.primitives.push(label([x, y], 0.3));
                }
                Robot::Arm { q1, ee, base, l1 } => {
                    let q1 = v(q1);
                    let elbow = [base[0] + l1 * q1.cos(), base[1] + l1 * q1.sin()];
                    let pts = vec![[base[0], base[1], 0.05], [elbow[0], elbow[1], 0.05], [v(ee[0]), v(ee[1]), 0.05]];
                    e.primitives.push(prim(PlanarPose::at(base[0], base[1], 0.025, 0.0), GREY, Shape::Cube([0.1, 0.1, 0.05])));
                    e.primitives.push(prim(PlanarPose::default(), colour, Shape::Line(pts, 0.02)));
                    e.primitives.push(prim(PlanarPose::at(v(ee[0]), v(ee[1]), 0.05, 0.0), [0.1, 0.1, 0.1, 1.0], Shape::Sphere([0.03; 3])));
                }
            }
            out.push(e);
        }
        if let Some(Payload { cols: [x, y, psi], grasp, disc }) = &self.payload {
            let (x, y, psi) = (v(*x), v(*y), v(*psi));
            let z = 0.3;
            let mut e = Entity { id: "payload".into(), primitives: Vec::new() };
            let mut rim: Vec<[f64; 3]> = grasp.iter().map(|g| [g[0], g[1], 0.0]).collect();
            if rim.len() > 2 {
                rim.push(rim[0]);
            }
            let pose = PlanarPose::at(x, y, z, psi);
            e.primitives.push(prim(pose, PAYLOAD, Shape::Line(rim, 0.04)));
            if let Some(r) = disc {
                e.primitives.push(prim(pose, [PAYLOAD[0], PAYLOAD[1], PAYLOAD[2], 0.4], Shape::Cylinder([2.0 * r, 2.0 * r, 0.01])));
            }
            e.primitives.push(prim(pose, [0.1, 0.1, 0.1, 1.0], Shape::Sphere([0.05; 3])));
            out.push(e);
        }
        for (k, (c, avoid, detect)) in self.obstacles.iter().enumerate() {
            let mut e = Entity { id: format!("obstacle{k}"), primitives: Vec::new() };
            e.primitives.push(prim(PlanarPose::at(c[0], c[1], 0.25, 0.0), OBSTACLE, Shape::Cylinder([2.0 * avoid, 2.0 * avoid, 0.5])));
            e.primitives.push(prim(PlanarPose::at(c[0], c[1], 0.005, 0.0), ZONE, Shape::Cylinder([2.0 * detect, 2.0 * detect, 0.01])));
            out.push(e);
        }
        if let Some(x_w) = self.wall {
            let e = Entity {
                id: "wall".into(),
                primitives: vec![prim(PlanarPose::at(x_w + 0.025, 0.0, 0.25, 0.0), GREY, Shape::Cube([0.05, 4.0, 0.5]))],
            };
            out.push(e);
        }
    }

    /// A frame per base (`agentI`) and for the payload, in `world`.
    fn frames(&self, row: &[f64], out: &mut Vec<Transform>) {
        out.clear();
        let v = |i: usize| row.get(i).copied().unwrap_or(f64::NAN);
        for (i, r) in self.robots.iter().enumerate() {
            let pose = match *r {
                Robot::Wmm { x, y, phi, .. } | Robot::Unicycle { x, y, phi } => PlanarPose::at(v(x), v(y), 0.0, v(phi)),
                Robot::Arm { base, .. } => PlanarPose::at(base[0], base[1], 0.0, 0.0),
            };
            out.push(Transform { parent: "world".into(), child: format!("agent{i}"), pose });
        }
        if let Some(Payload { cols: [x, y, psi], .. }) = &self.payload {
            out.push(Transform { parent: "world".into(), child: "payload".into(), pose: PlanarPose::at(v(*x), v(*y), 0.3, v(*psi)) });
        }
    }
}

impl DerivedChannel for SceneChannel {
    fn topic(&self) -> String {
        match self.kind {
            Kind::Scene => "/scene".into(),
            Kind::Frames => "/tf".into(),
        }
    }

    fn schema_name(&self) -> String {
        match self.kind {
            Kind::Scene => foxglove::SCENE_UPDATE.into(),
            Kind::Frames => foxglove::FRAME_TRANSFORMS.into(),
        }
    }

    fn schema(&self) -> String {
        match self.kind {
            Kind::Scene => foxglove::scene_update_schema(),
            Kind::Frames => foxglove::frame_transforms_schema(),
        }
    }

    fn interval_ns(&self) -> u64 {
        (1e9 / SCENE_RATE) as u64
    }

    fn encode(&mut self, row: &[f64], stamp_ns: u64, buf: &mut Vec<u8>) {
        match self.kind {
            Kind::Scene => {
                self.layout.entities(row, &mut self.entities);
                foxglove::encode_scene_update(buf, stamp_ns, "world", &self.entities);
            }
            Kind::Frames => {
                self.layout.frames(row, &mut self.frames);
                foxglove::encode_frame_transforms(buf, stamp_ns, &self.frames);
            }
        }
    }
}
