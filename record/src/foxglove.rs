//! Foxglove's own scene schemas in their ROS 2 form (`foxglove_msgs/msg/SceneUpdate`,
//! `foxglove_msgs/msg/FrameTransforms`), so Foxglove's 3D panel draws a record with no
//! configuration, and a CDR encoder for the subset a planar scene needs: cubes, spheres,
//! cylinders, lines and labels, posed in the plane (`z` up, a yaw about it).

use crate::cdr::CdrWriter;

pub const SCENE_UPDATE: &str = "foxglove_msgs/msg/SceneUpdate";
pub const FRAME_TRANSFORMS: &str = "foxglove_msgs/msg/FrameTransforms";

const SEPARATOR: &str = "================================================================================";

/// The definitions the scene's types use, each once, in `MSG:` sections after the main one.
fn definition(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, body) in deps {
        s.push_str(&format!("{SEPARATOR}\nMSG: {name}\n{body}"));
    }
    s
}

const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
const DURATION: (&str, &str) = ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n");
const POSE: (&str, &str) = ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n");
const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
const QUATERNION: (&str, &str) = ("geometry_msgs/Quaternion", "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n");
const VECTOR3: (&str, &str) = ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
const COLOR: (&str, &str) = ("foxglove_msgs/Color", "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n");

/// `foxglove_msgs/msg/SceneUpdate` with every type it uses.
pub fn scene_update_schema() -> String {
    definition(
        "foxglove_msgs/SceneEntityDeletion[] deletions\nfoxglove_msgs/SceneEntity[] entities\n",
        &[
            ("foxglove_msgs/SceneEntityDeletion", "uint8 MATCHING_ID=0\nuint8 ALL=1\nbuiltin_interfaces/Time timestamp\nuint8 type\nstring id\n"),
            (
                "foxglove_msgs/SceneEntity",
                "builtin_interfaces/Time timestamp\nstring frame_id\nstring id\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n\
                 foxglove_msgs/KeyValuePair[] metadata\nfoxglove_msgs/ArrowPrimitive[] arrows\nfoxglove_msgs/CubePrimitive[] cubes\n\
                 foxglove_msgs/SpherePrimitive[] spheres\nfoxglove_msgs/CylinderPrimitive[] cylinders\nfoxglove_msgs/LinePrimitive[] lines\n\
                 foxglove_msgs/TriangleListPrimitive[] triangles\nfoxglove_msgs/TextPrimitive[] texts\nfoxglove_msgs/ModelPrimitive[] models\n",
            ),
            TIME,
            DURATION,
            ("foxglove_msgs/KeyValuePair", "string key\nstring value\n"),
            (
                "foxglove_msgs/ArrowPrimitive",
                "geometry_msgs/Pose pose\nfloat64 shaft_length\nfloat64 shaft_diameter\nfloat64 head_length\nfloat64 head_diameter\nfoxglove_msgs/Color color\n",
            ),
            ("foxglove_msgs/CubePrimitive", "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n"),
            ("foxglove_msgs/SpherePrimitive", "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n"),
            (
                "foxglove_msgs/CylinderPrimitive",
                "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfloat64 bottom_scale\nfloat64 top_scale\nfoxglove_msgs/Color color\n",
            ),
            (
                "foxglove_msgs/LinePrimitive",
                "uint8 LINE_STRIP=0\nuint8 LINE_LOOP=1\nuint8 LINE_LIST=2\nuint8 type\ngeometry_msgs/Pose pose\nfloat64 thickness\nbool scale_invariant\n\
                 geometry_msgs/Point[] points\nfoxglove_msgs/Color color\nfoxglove_msgs/Color[] colors\nuint32[] indices\n",
            ),
            (
                "foxglove_msgs/TriangleListPrimitive",
                "geometry_msgs/Pose pose\ngeometry_msgs/Point[] points\nfoxglove_msgs/Color color\nfoxglove_msgs/Color[] colors\nuint32[] indices\n",
            ),
            (
                "foxglove_msgs/TextPrimitive",
                "geometry_msgs/Pose pose\nbool billboard\nfloat64 font_size\nbool scale_invariant\nfoxglove_msgs/Color color\nstring text\n",
            ),
            (
                "foxglove_msgs/ModelPrimitive",
                "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nfoxglove_msgs/Color color\nbool override_color\nstring url\nstring media_type\nuint8[] data\n",
            ),
            POSE,
            POINT,
            QUATERNION,
            VECTOR3,
            COLOR,
        ],
    )
}

/// `foxglove_msgs/msg/FrameTransforms` with every type it uses.
pub fn frame_transforms_schema() -> String {
    definition(
        "foxglove_msgs/FrameTransform[] transforms\n",
        &[
            (
                "foxglove_msgs/FrameTransform",
                "builtin_interfaces/Time timestamp\nstring parent_frame_id\nstring child_frame_id\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
            ),
            TIME,
            VECTOR3,
            QUATERNION,
        ],
    )
}

/// A pose in the plane: a position (z up) and a yaw about z, rad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanarPose {
    pub position: [f64; 3],
    pub yaw: f64,
}

impl PlanarPose {
    pub fn at(x: f64, y: f64, z: f64, yaw: f64) -> Self {
        PlanarPose { position: [x, y, z], yaw }
    }
}

/// What a primitive looks like.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A box of this size (x, y, z), centred on the pose.
    Cube([f64; 3]),
    /// An ellipsoid of these diameters.
    Sphere([f64; 3]),
    /// A cylinder (diameters x, y; height z), its axis along the pose's z.
    Cylinder([f64; 3]),
    /// A strip of segments through these points (in the pose's frame), this thick, m.
    Line(Vec<[f64; 3]>, f64),
    /// A label that faces the camera, this high, m.
    Text(String, f64),
}

/// One primitive of an entity: a shape, its pose and its colour (RGBA, 0–1).
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    pub pose: PlanarPose,
    pub colour: [f64; 4],
    pub shape: Shape,
}

/// One thing in the scene (a robot, the payload, an obstacle), replaced by id at each update.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Entity {
    pub id: String,
    pub primitives: Vec<Primitive>,
}

/// A transform from `parent` to `child`, in the plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Transform {
    pub parent: String,
    pub child: String,
    pub pose: PlanarPose,
}

fn time(w: &mut CdrWriter<'_>, stamp_ns: u64) {
    // builtin_interfaces/Time's seconds are an int32: saturate past 2038 rather than wrap.
    let sec = i32::try_from(stamp_ns / 1_000_000_000).unwrap_or(i32::MAX);
    w.i32(sec).u32((stamp_ns % 1_000_000_000) as u32);
}

fn quaternion(w: &mut CdrWriter<'_>, yaw: f64) {
    let (s, c) = (0.5 * yaw).sin_cos();
    w.f64(0.0).f64(0.0).f64(s).f64(c);
}

fn pose(w: &mut CdrWriter<'_>, p: &PlanarPose) {
    let [x, y, z] = p.position;
    w.f64(x).f64(y).f64(z);
    quaternion(w, p.yaw);
}

fn colour(w: &mut CdrWriter<'_>, c: &[f64; 4]) {
    for v in c {
        w.f64(*v);
    }
}

fn vector(w: &mut CdrWriter<'_>, v: &[f64; 3]) {
    for x in v {
        w.f64(*x);
    }
}

/// Encodes a `SceneUpdate` of `entities`, all in frame `frame`, stamped `stamp_ns`.
pub fn encode_scene_update(buf: &mut Vec<u8>, stamp_ns: u64, frame: &str, entities: &[Entity]) {
    let mut w = CdrWriter::new(buf);
    w.len(0);
    w.len(entities.len());
    for e in entities {
        time(&mut w, stamp_ns);
        w.string(frame).string(&e.id);
        w.i32(0).u32(0); // lifetime: until replaced
        w.bool(false); // frame_locked
        w.len(0).len(0); // metadata, arrows
        let of = |f: fn(&Shape) -> bool| e.primitives.iter().filter(move |p| f(&p.shape));
        w.len(of(|s| matches!(s, Shape::Cube(_))).count());
        for p in of(|s| matches!(s, Shape::Cube(_))) {
            let Shape::Cube(size) = &p.shape else { unreachable!() };
            pose(&mut w, &p.pose);
            vector(&mut w, size);
            colour(&mut w, &p.colour);
        }
        w.len(of(|s| matches!(s, Shape::Sphere(_))).count());
        for p in of(|s| matches!(s, Shape::Sphere(_))) {
            let Shape::Sphere(size) = &p.shape else { unreachable!() };
            pose(&mut w, &p.pose);
            vector(&mut w, size);
            colour(&mut w, &p.colour);
        }
        w.len(of(|s| matches!(s, Shape::Cylinder(_))).count());
        for p in of(|s| matches!(s, Shape::Cylinder(_))) {
            let Shape::Cylinder(size) = &p.shape else { unreachable!() };
            pose(&mut w, &p.pose);
            vector(&mut w, size);
            w.f64(1.0).f64(1.0);
            colour(&mut w, &p.colour);
        }
        w.len(of(|s| matches!(s, Shape::Line(..))).count());
        for p in of(|s| matches!(s, Shape::Line(..))) {
            let Shape::Line(points, thickness) = &p.shape else { unreachable!() };
            w.u8(0); // LINE_STRIP
            pose(&mut w, &p.pose);
            w.f64(*thickness).bool(false);
            w.len(points.len());
            for q in points {
                vector(&mut w, q);
            }
            colour(&mut w, &p.colour);
            w.len(0).len(0); // colors, indices
        }
        w.len(0); // triangles
        w.len(of(|s| matches!(s, Shape::Text(..))).count());
        for p in of(|s| matches!(s, Shape::Text(..))) {
            let Shape::Text(text, size) = &p.shape else { unreachable!() };
            pose(&mut w, &p.pose);
            w.bool(true).f64(*size).bool(false);
            colour(&mut w, &p.colour);
            w.string(text);
        }
        w.len(0); // models
    }
}

/// Encodes a `FrameTransforms` of `transforms`, stamped `stamp_ns`.
pub fn encode_frame_transforms(buf: &mut Vec<u8>, stamp_ns: u64, transforms: &[Transform]) {
    let mut w = CdrWriter::new(buf);
    w.len(transforms.len());
    for t in transforms {
        time(&mut w, stamp_ns);
        w.string(&t.parent).string(&t.child);
        vector(&mut w, &t.pose.position);
        quaternion(&mut w, t.pose.yaw);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_type_used_is_defined_once() {
        for schema in [scene_update_schema(), frame_transforms_schema()] {
            let defined: Vec<&str> = schema.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
            let mut used: Vec<&str> = schema
                .lines()
                .filter_map(|l| l.split_whitespace().next())
                .filter(|t| t.contains('/'))
                .map(|t| t.trim_end_matches("[]"))
                .collect();
            used.sort();
            used.dedup();
            for u in &used {
                assert_eq!(defined.iter().filter(|d| *d == u).count(), 1, "{u} in\n{schema}");
            }
            assert_eq!(defined.len(), used.len(), "{schema}");
        }
    }

    #[test]
    fn a_transform_encodes_as_cdr() {
        let mut buf = Vec::new();
        let t = Transform { parent: "world".into(), child: "a".into(), pose: PlanarPose::at(1.0, 2.0, 0.0, std::f64::consts::PI) };
        encode_frame_transforms(&mut buf, 1_500_000_000, &[t]);
        // header, count, sec, nanosec, "world\0" (4+6), "a\0" (4+2) padded to 8, 7 float64s.
        assert_eq!(&buf[..4], &[0, 1, 0, 0]);
        assert_eq!(u32::from_le_bytes(buf[4..8].try_into().unwrap()), 1);
        assert_eq!(i32::from_le_bytes(buf[8..12].try_into().unwrap()), 1);
        assert_eq!(u32::from_le_bytes(buf[12..16].try_into().unwrap()), 500_000_000);
        assert_eq!(buf.len(), 4 + 4 + 8 + 10 + 2 + 6 + 2 + 56);
        let w = f64::from_le_bytes(buf[buf.len() - 8..].try_into().unwrap());
        assert!(w.abs() < 1e-15, "yaw π: w = cos(π/2)");
    }
}
