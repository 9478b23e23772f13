//! Run folders' logs: the rollout as an MCAP file with one JSON channel per kind of record
//! (readable in Foxglove: plot `/model_error.post` or `/timing.plan_ms` over time), and reading
//! the model errors back for `limber errors`.

use adapt::closed_loop::Rollout;
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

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
pub fn write_mcap(path: &Path, rollout: &Rollout, layout: &[String], dt: f64) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("create {}", path.display()))?;
    let mut w = mcap::Writer::new(BufWriter::new(file))?;
    let mut ids = BTreeMap::new();
    for (topic, schema) in CHANNELS {
        let schema_id = w.add_schema(&topic[1..], "jsonschema", schema.as_bytes())?;
        ids.insert(topic, w.add_channel(schema_id, topic, "json", &BTreeMap::new())?);
    }
    let mut sequence = 0u32;
    let mut write = |w: &mut mcap::Writer<_>, topic: &str, t: usize, value: serde_json::Value| -> Result<()> {
        let ns = (t as f64 * dt * 1e9) as u64;
        sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: ids[topic],
            sequence,
            log_time: ns,
            publish_time: ns,
        };
        w.write_to_known_channel(&header, value.to_string().as_bytes())?;
        Ok(())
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
        let v: serde_json::Value = serde_json::from_slice(&message.data)?;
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
