//! Run folders' logs: the rollout as an MCAP file with one JSON channel per kind of record
//! (readable in Foxglove: plot `/model_error.post` or `/timing.plan_ms` over time), the scene's
//! geoms as Foxglove `SceneUpdate`s on `/scene` (its 3-D panel) and, with a video, the frames as
//! `CompressedImage`s on `/camera`, both in Foxglove's own protobuf schemas (the `foxglove`
//! crate's); and reading the model errors back for `limber errors`.

use adapt::closed_loop::Rollout;
use anyhow::{Context, Result};
use envs::render::{SceneGeom, Shape};
use foxglove::messages::{
    Color, CompressedImage, CubePrimitive, CylinderPrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, Timestamp, TriangleListPrimitive, Vector3,
};
use foxglove::Encode;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

/// The scene's geoms at some steps, and JPEG frames at some steps (empty without a video).
#[derive(Default)]
pub struct Media {
    pub scenes: Vec<(usize, Vec<SceneGeom>)>,
    pub frames: Vec<(usize, Vec<u8>)>,
}

/// (topic, JSON schema) of every channel.
const CHANNELS: [(&str, &str); 6] = [
    (
        "/observation",
        r#"{"type":"object","properties":{"t":{"type":"integer"},"values":{"type":"array","items":{"type":"number"}},"names":{"type":"array","items":{"type":"string"}}}}"#,
    ),
    (
        "/action",
        r#"{"type":"object","properties":{"t":{"type":"integer"},"values":{"type":"array","items":{"type":"number"}}}}"#,
    ),
    (
        "/reward",
        r#"{"type":"object","properties":{"t":{"type":"integer"},"total":{"type":"number"},"terms":{"type":"object"}}}"#,
    ),
    (
        "/model_error",
        r#"{"type":"object","properties":{"t":{"type":"integer"},"k":{"type":"integer"},"pre":{"type":"number"},"post":{"type":"number"}}}"#,
    ),
    (
        "/timing",
        r#"{"type":"object","properties":{"t":{"type":"integer"},"adapt_ms":{"type":"number"},"plan_ms":{"type":"number"},"env_ms":{"type":"number"},"dropped_candidates":{"type":"integer"}}}"#,
    ),
    (
        "/perturbation",
        r#"{"type":"object","properties":{"t":{"type":"integer"},"event":{"type":"string"}}}"#,
    ),
];

/// Writes `rollout` to `path`; log times are simulated seconds (`dt` per step).
pub fn write_mcap(path: &Path, rollout: &Rollout, layout: &[String], dt: f64, media: &Media) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("create {}", path.display()))?;
    let mut w = mcap::Writer::new(BufWriter::new(file))?;
    let mut ids = BTreeMap::new();
    for (topic, schema) in CHANNELS {
        let schema_id = w.add_schema(&topic[1..], "jsonschema", schema.as_bytes())?;
        ids.insert(topic, w.add_channel(schema_id, topic, "json", &BTreeMap::new())?);
    }
    let mut protobuf = |w: &mut mcap::Writer<_>, topic: &'static str, schema: foxglove::Schema| -> Result<()> {
        let schema_id = w.add_schema(&schema.name, &schema.encoding, &schema.data)?;
        ids.insert(topic, w.add_channel(schema_id, topic, "protobuf", &BTreeMap::new())?);
        Ok(())
    };
    if !media.scenes.is_empty() {
        protobuf(
            &mut w,
            "/scene",
            SceneUpdate::get_schema().expect("a well-known schema"),
        )?;
    }
    if !media.frames.is_empty() {
        protobuf(
            &mut w,
            "/camera",
            CompressedImage::get_schema().expect("a well-known schema"),
        )?;
    }
    let mut sequence = 0u32;
    let ns = |t: usize| (t as f64 * dt * 1e9) as u64;
    let mut write_bytes = |w: &mut mcap::Writer<_>, topic: &str, t: usize, bytes: &[u8]| -> Result<()> {
        sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: ids[topic],
            sequence,
            log_time: ns(t),
            publish_time: ns(t),
        };
        w.write_to_known_channel(&header, bytes)?;
        Ok(())
    };
    let stamp = |t: usize| Timestamp::new((t as f64 * dt) as u32, (ns(t) % 1_000_000_000) as u32);
    let mut fixed: Option<Vec<SceneGeom>> = None;
    for (t, geoms) in &media.scenes {
        // Geoms fixed to the world go out once, and again only when a perturbation changes them.
        let now: Vec<SceneGeom> = geoms.iter().filter(|g| g.fixed).cloned().collect();
        let send_fixed = fixed.as_ref() != Some(&now);
        let entities = geoms
            .iter()
            .enumerate()
            .filter(|(_, g)| !g.fixed || send_fixed)
            .map(|(i, g)| entity(i, g, stamp(*t)))
            .collect();
        fixed = Some(now);
        let update = SceneUpdate {
            deletions: vec![],
            entities,
        };
        let mut bytes = vec![];
        update.encode(&mut bytes)?;
        write_bytes(&mut w, "/scene", *t, &bytes)?;
    }
    for (t, jpeg) in &media.frames {
        let image = CompressedImage {
            timestamp: Some(stamp(*t)),
            frame_id: "camera".into(),
            data: jpeg.clone().into(),
            format: "jpeg".into(),
        };
        let mut bytes = vec![];
        image.encode(&mut bytes)?;
        write_bytes(&mut w, "/camera", *t, &bytes)?;
    }
    let mut write = |w: &mut mcap::Writer<_>, topic: &str, t: usize, value: serde_json::Value| -> Result<()> {
        write_bytes(w, topic, t, value.to_string().as_bytes())
    };
    for r in &rollout.records {
        let t = r.t;
        write(
            &mut w,
            "/observation",
            t,
            serde_json::json!({"t": t, "values": r.obs, "names": if t == 0 { layout.to_vec() } else { vec![] }}),
        )?;
        write(&mut w, "/action", t, serde_json::json!({"t": t, "values": r.action}))?;
        let terms: serde_json::Map<String, serde_json::Value> = r
            .reward_terms
            .iter()
            .map(|(k, v)| (k.to_string(), (*v).into()))
            .collect();
        write(
            &mut w,
            "/reward",
            t,
            serde_json::json!({"t": t, "total": r.reward, "terms": terms}),
        )?;
        if let (Some(pre), Some(post)) = (r.pre_error, r.post_error) {
            write(
                &mut w,
                "/model_error",
                t,
                serde_json::json!({"t": t, "k": rollout.error_horizon, "pre": pre, "post": post}),
            )?;
        }
        write(
            &mut w,
            "/timing",
            t,
            serde_json::json!({"t": t, "adapt_ms": r.adapt_ms, "plan_ms": r.plan_ms, "env_ms": r.env_ms, "dropped_candidates": r.dropped}),
        )?;
        if let Some(e) = &r.event {
            write(&mut w, "/perturbation", t, serde_json::json!({"t": t, "event": e}))?;
        }
    }
    w.finish()?;
    Ok(())
}

/// A MuJoCo geom as a Foxglove scene entity (id = its index and name, frame `world`).
fn entity(index: usize, g: &SceneGeom, timestamp: Timestamp) -> SceneEntity {
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(&g.rot));
    let q = UnitQuaternion::from_rotation_matrix(&rot);
    let at = |offset: [f64; 3]| {
        // A point `offset` in the geom's frame, in the world frame.
        let p = rot * nalgebra::Vector3::from(offset) + nalgebra::Vector3::from(g.pos);
        Pose {
            position: Some(Vector3 { x: p.x, y: p.y, z: p.z }),
            orientation: Some(Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            }),
        }
    };
    let colour = Some(Color {
        r: g.rgba[0] as f64,
        g: g.rgba[1] as f64,
        b: g.rgba[2] as f64,
        a: g.rgba[3] as f64,
    });
    let v = |x: f64, y: f64, z: f64| Some(Vector3 { x, y, z });
    let [a, b, c] = g.size;
    let sphere = |offset, size| SpherePrimitive {
        pose: Some(at(offset)),
        size,
        color: colour,
    };
    let cylinder = |size| CylinderPrimitive {
        pose: Some(at([0.0; 3])),
        size,
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: colour,
    };
    let cube = |offset, size| CubePrimitive {
        pose: Some(at(offset)),
        size,
        color: colour,
    };
    let mut e = SceneEntity {
        timestamp: Some(timestamp),
        frame_id: "world".into(),
        id: format!("{index}:{}", g.name),
        ..Default::default()
    };
    match &g.shape {
        Shape::Box => e.cubes.push(cube([0.0; 3], v(2.0 * a, 2.0 * b, 2.0 * c))),
        Shape::Sphere => e.spheres.push(sphere([0.0; 3], v(2.0 * a, 2.0 * a, 2.0 * a))),
        Shape::Ellipsoid => e.spheres.push(sphere([0.0; 3], v(2.0 * a, 2.0 * b, 2.0 * c))),
        Shape::Cylinder => e.cylinders.push(cylinder(v(2.0 * a, 2.0 * a, 2.0 * b))),
        Shape::Capsule => {
            // A cylinder along the local z axis with a sphere at each end.
            e.cylinders.push(cylinder(v(2.0 * a, 2.0 * a, 2.0 * b)));
            for end in [-b, b] {
                e.spheres.push(sphere([0.0, 0.0, end], v(2.0 * a, 2.0 * a, 2.0 * a)));
            }
        }
        // An infinite plane (size 0) is drawn 100 m across; its top face is the plane.
        Shape::Plane => {
            let half = |s: f64| if s > 0.0 { s } else { 50.0 };
            e.cubes
                .push(cube([0.0, 0.0, -0.005], v(2.0 * half(a), 2.0 * half(b), 0.01)));
        }
        Shape::HeightField { rows, cols, size, data } => {
            // Two triangles per grid cell, at most 200 × 20 cells.
            let (rs, cs) = (rows.div_ceil(20).max(1), cols.div_ceil(200).max(1));
            let (ri, ci): (Vec<usize>, Vec<usize>) =
                ((0..*rows).step_by(rs).collect(), (0..*cols).step_by(cs).collect());
            let point = |r: usize, c: usize| Point3 {
                x: -size[0] + 2.0 * size[0] * c as f64 / (cols - 1).max(1) as f64,
                y: -size[1] + 2.0 * size[1] * r as f64 / (rows - 1).max(1) as f64,
                z: data[r * cols + c] as f64 * size[2],
            };
            let mut points = vec![];
            for w in ri.windows(2) {
                for u in ci.windows(2) {
                    let (p00, p01, p10, p11) = (
                        point(w[0], u[0]),
                        point(w[0], u[1]),
                        point(w[1], u[0]),
                        point(w[1], u[1]),
                    );
                    points.extend([p00, p01, p10, p10, p01, p11]);
                }
            }
            e.triangles.push(TriangleListPrimitive {
                pose: Some(at([0.0; 3])),
                points,
                color: colour,
                ..Default::default()
            });
        }
        Shape::Mesh => {}
    }
    e
}

/// One step's K-step model errors, read back from a rollout log.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ErrorRow {
    pub t: usize,
    pub k: usize,
    pub pre: f64,
    pub post: f64,
}

/// A perturbation taking effect: (step, description).
pub type Event = (usize, String);

/// The `/model_error` channel of `path`, and the steps at which perturbations took effect.
pub fn read_errors(path: &Path) -> Result<(Vec<ErrorRow>, Vec<Event>)> {
    let bytes = std::fs::read(path).with_context(|| format!("read {}", path.display()))?;
    let (mut rows, mut events) = (vec![], vec![]);
    for message in
        mcap::MessageStream::new(&bytes).with_context(|| format!("{} is not an MCAP file", path.display()))?
    {
        let message = message.with_context(|| format!("{}: a corrupt record", path.display()))?;
        if !matches!(message.channel.topic.as_str(), "/model_error" | "/perturbation") {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&message.data)
            .with_context(|| format!("{}: {} is not JSON", path.display(), message.channel.topic))?;
        let num = |k: &str| {
            v[k].as_f64()
                .with_context(|| format!("{}: {} lacks `{k}`", path.display(), message.channel.topic))
        };
        match message.channel.topic.as_str() {
            "/model_error" => rows.push(ErrorRow {
                t: num("t")? as usize,
                k: num("k")? as usize,
                pre: num("pre")?,
                post: num("post")?,
            }),
            "/perturbation" => events.push((num("t")? as usize, v["event"].as_str().unwrap_or_default().to_string())),
            _ => {}
        }
    }
    anyhow::ensure!(!rows.is_empty(), "{} has no /model_error messages", path.display());
    Ok((rows, events))
}
