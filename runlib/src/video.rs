//! Rollout videos. Frames come from `envs::render` (MuJoCo's renderer) after the rollout, from the
//! snapshots it recorded, so a video never slows the control loop; each pane gets a text overlay
//! (step, return so far, pre/post K-step error, the perturbation event). Frames are H.264 from
//! OpenH264, which its crate compiles from source (no system codec to install), in an MP4 file
//! (`mp4`), one frame per `frame_stride` control steps: real time at the control dt.

use adapt::closed_loop::Rollout;
use anyhow::{ensure, Context, Result};
use envs::render::{RenderOptions, Renderer, Snapshot};
use envs::Env;
use mp4::{AvcConfig, MediaConfig, Mp4Config, Mp4Sample, Mp4Writer, TrackConfig, TrackType};
use openh264::encoder::{Encoder, EncoderConfig, FrameRate, IntraFramePeriod, Profile, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use openh264::OpenH264API;
use plotters::prelude::*;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Control steps per video frame: every step up to 30 frames per second, every n-th above.
pub fn frame_stride(dt: f64) -> usize {
    ((1.0 / 30.0) / dt).round().max(1.0) as usize
}

/// What one rollout leaves for drawing it: the env (for its model) and the snapshots taken every
/// `frame_stride` steps, each with its step.
pub struct Recording {
    pub env: Env,
    pub frames: Vec<(usize, Snapshot)>,
}

/// One pane of a video: a rollout, its recording, and an optional label (side by side).
pub struct Pane<'a> {
    pub label: Option<String>,
    pub recording: &'a Recording,
    pub rollout: &'a Rollout,
}

/// An H.264 stream into an MP4 file, frame by frame.
pub struct Mp4Video {
    encoder: Encoder,
    mp4: Mp4Writer<BufWriter<File>>,
    yuv: YUVBuffer,
    width: usize,
    height: usize,
    frame_ms: u32,
    frames: u64,
    track: bool,
}

/// The NAL units of an Annex B stream, without their start codes.
fn nal_units(stream: &[u8]) -> impl Iterator<Item = &[u8]> {
    openh264::nal_units(stream).map(|n| {
        let skip = if n.starts_with(&[0, 0, 0, 1]) { 4 } else { 3 };
        &n[skip..]
    })
}

impl Mp4Video {
    /// `frame_seconds` is the time each frame stands for (the control dt × the frame stride).
    pub fn create(path: &Path, width: usize, height: usize, frame_seconds: f64) -> Result<Self> {
        ensure!(
            width.is_multiple_of(2) && height.is_multiple_of(2) && width > 0 && height > 0,
            "video size {width}×{height}: H.264 needs an even width and height"
        );
        let fps = 1.0 / frame_seconds;
        // A fixed quantizer instead of a bit rate: rate control would drop frames, and every frame
        // is kept so that the video's frame count and time match the rollout's.
        let config = EncoderConfig::new()
            .debug(false)
            .max_frame_rate(FrameRate::from_hz(fps as f32))
            .rate_control_mode(RateControlMode::Off)
            .qp(QpRange::new(24, 28))
            .skip_frames(false)
            // Baseline plays in every browser; a key frame every 2 s lets players seek.
            .profile(Profile::Baseline)
            .intra_frame_period(IntraFramePeriod::from_num_frames((2.0 * fps).round() as u32));
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config).context("open the H.264 encoder")?;
        let file = File::create(path).with_context(|| format!("create {}", path.display()))?;
        let brand = |s: &str| s.parse().expect("a four-character code");
        let mp4 = Mp4Writer::write_start(
            BufWriter::new(file),
            &Mp4Config {
                major_brand: brand("isom"),
                minor_version: 512,
                compatible_brands: ["isom", "iso2", "avc1", "mp41"].map(brand).to_vec(),
                timescale: 1000,
            },
        )?;
        Ok(Self {
            encoder,
            mp4,
            yuv: YUVBuffer::new(width, height),
            width,
            height,
            frame_ms: (frame_seconds * 1000.0).round() as u32,
            frames: 0,
            track: false,
        })
    }

    /// Appends one RGB frame (width × height × 3 bytes, rows from the top).
    pub fn push(&mut self, rgb: &[u8]) -> Result<()> {
        self.yuv.read_rgb8(RgbSliceU8::new(rgb, (self.width, self.height)));
        let stream = self.encoder.encode(&self.yuv).context("encode a video frame")?.to_vec();
        // MP4 keeps the parameter sets in the track header and each frame's NAL units with
        // 4-byte lengths instead of start codes.
        let (mut sample, mut key, mut sps, mut pps) = (vec![], false, None, None);
        for nal in nal_units(&stream) {
            match nal[0] & 0x1f {
                7 => sps = Some(nal.to_vec()),
                8 => pps = Some(nal.to_vec()),
                kind => {
                    key |= kind == 5;
                    sample.extend((nal.len() as u32).to_be_bytes());
                    sample.extend(nal);
                }
            }
        }
        if !self.track {
            let (Some(sps), Some(pps)) = (sps, pps) else {
                anyhow::bail!("the H.264 encoder's first frame carries no parameter sets");
            };
            self.mp4.add_track(&TrackConfig {
                track_type: TrackType::Video,
                timescale: 1000,
                language: "und".into(),
                media_conf: MediaConfig::AvcConfig(AvcConfig {
                    width: self.width as u16,
                    height: self.height as u16,
                    seq_param_set: sps,
                    pic_param_set: pps,
                }),
            })?;
            self.track = true;
        }
        self.mp4.write_sample(
            1,
            &Mp4Sample {
                start_time: self.frames * self.frame_ms as u64,
                duration: self.frame_ms,
                rendering_offset: 0,
                is_sync: key,
                bytes: sample.into(),
            },
        )?;
        self.frames += 1;
        Ok(())
    }

    /// Writes the index; returns the number of frames.
    pub fn finish(mut self) -> Result<u64> {
        self.mp4.write_end()?;
        Ok(self.frames)
    }
}

/// The overlay of step `t` of a pane: label, step and return so far (`returns[t]`, the running
/// sum), the K-step errors of the step's model (pre → post), and for 2 s after it the
/// perturbation that took effect.
fn overlay_lines(pane: &Pane, returns: &[f64], t: usize, dt: f64) -> Vec<(String, RGBColor)> {
    let records = &pane.rollout.records;
    let mut lines = vec![];
    if let Some(label) = &pane.label {
        lines.push((label.clone(), RGBColor(255, 220, 90)));
    }
    let ret = returns[t];
    lines.push((
        format!("t {:.1} s  step {t}  return {ret:.1}", (t + 1) as f64 * dt),
        WHITE,
    ));
    // The errors are known K steps later; show the newest one known by step t.
    let k = pane.rollout.error_horizon;
    if let Some(r) = t.checked_sub(k).map(|s| &records[s]) {
        if let (Some(pre), Some(post)) = (r.pre_error, r.post_error) {
            lines.push((format!("{k}-step error {pre:.3} → {post:.3}"), WHITE));
        }
    }
    let recent = (2.0 / dt).round() as usize;
    if let Some(r) = records[t.saturating_sub(recent)..=t]
        .iter()
        .rev()
        .find(|r| r.event.is_some())
    {
        lines.push((
            format!("step {}: {}", r.t, r.event.as_deref().unwrap_or_default()),
            RGBColor(255, 90, 90),
        ));
    }
    lines
}

/// Draws `lines` at the top left of an RGB frame, on a dark band so they read on any scene.
fn draw_overlay(rgb: &mut [u8], width: usize, height: usize, lines: &[(String, RGBColor)]) -> Result<()> {
    crate::plots::register_font();
    let size = (height as f64 / 18.0).max(10.0);
    let root = BitMapBackend::with_buffer(rgb, (width as u32, height as u32)).into_drawing_area();
    let band = (lines.len() as f64 * size * 1.25 + size * 0.5) as i32;
    root.draw(&Rectangle::new(
        [(0, 0), (width as i32, band)],
        RGBAColor(0, 0, 0, 0.45).filled(),
    ))?;
    for (i, (text, colour)) in lines.iter().enumerate() {
        let y = (size * 0.3 + i as f64 * size * 1.25) as i32;
        root.draw(&Text::new(
            text.as_str(),
            ((size * 0.4) as i32, y),
            ("sans-serif", size).into_font().color(colour),
        ))?;
    }
    root.present()?;
    Ok(())
}

/// JPEG of an RGB frame, for the MCAP log's `/camera`.
fn jpeg(rgb: &[u8], width: usize, height: usize) -> Result<Vec<u8>> {
    let mut out = vec![];
    jpeg_encoder::Encoder::new(&mut out, 85).encode(rgb, width as u16, height as u16, jpeg_encoder::ColorType::Rgb)?;
    Ok(out)
}

/// A pane's frames as JPEG, each with its step.
pub type Jpegs = Vec<(usize, Vec<u8>)>;

/// Opens a renderer per pane (fails at once without EGL, naming the packages).
pub fn renderers(envs: &[&Env], options: &RenderOptions) -> Result<Vec<Renderer>> {
    envs.iter()
        .map(|e| Renderer::new(e, options).map_err(anyhow::Error::from))
        .collect()
}

/// Renders the panes side by side into `path` (every pane has the same frames); returns each
/// pane's frames as JPEG with their step, for the pane's MCAP log. `progress(done, frames)`
/// follows along.
pub fn write(
    path: &Path,
    panes: &[Pane],
    renderers: &mut [Renderer],
    (dt, stride): (f64, usize),
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<Jpegs>> {
    let (w, h) = {
        let o = renderers[0].options();
        (o.width, o.height)
    };
    let n = panes.len();
    let mut video = Mp4Video::create(path, w * n, h, dt * stride as f64)?;
    let mut frame = vec![0u8; w * n * h * 3];
    let mut jpegs = vec![vec![]; n];
    let count = panes.iter().map(|p| p.recording.frames.len()).min().unwrap_or(0);
    // Each pane's return after every step, summed once.
    let returns: Vec<Vec<f64>> = panes
        .iter()
        .map(|p| {
            p.rollout
                .records
                .iter()
                .scan(0.0, |sum, r| {
                    *sum += r.reward;
                    Some(*sum)
                })
                .collect()
        })
        .collect();
    for f in 0..count {
        for (i, (pane, renderer)) in panes.iter().zip(renderers.iter_mut()).enumerate() {
            let (t, snapshot) = &pane.recording.frames[f];
            let mut rgb = renderer.render(snapshot)?.to_vec();
            draw_overlay(&mut rgb, w, h, &overlay_lines(pane, &returns[i], *t, dt))?;
            jpegs[i].push((*t, jpeg(&rgb, w, h)?));
            for (row, line) in rgb.chunks(w * 3).enumerate() {
                let start = (row * w * n + i * w) * 3;
                frame[start..start + w * 3].copy_from_slice(line);
            }
        }
        video.push(&frame)?;
        progress(f + 1, count);
    }
    video.finish()?;
    Ok(jpegs)
}

/// Frames per second at `options`' size over `frames` snapshots of a rollout of `env` with a
/// fixed gait: MuJoCo's renderer alone, and the whole video path (render, overlay, H.264).
pub fn bench(env: &mut Env, options: &RenderOptions, frames: usize) -> Result<(f64, f64)> {
    env.reset(0)?;
    let gait: Vec<f64> = (0..env.act_dim())
        .map(|i| if i % 2 == 0 { 0.7 } else { -0.5 })
        .collect();
    let mut snapshots = vec![];
    for _ in 0..frames.max(1) {
        env.step(&gait)?;
        snapshots.push(Snapshot::of(env));
    }
    let mut renderer = Renderer::new(env, options)?;
    renderer.render(&snapshots[0])?;
    let clock = std::time::Instant::now();
    for s in &snapshots {
        std::hint::black_box(renderer.render(s)?);
    }
    let render_fps = snapshots.len() as f64 / clock.elapsed().as_secs_f64();
    let (w, h) = (options.width, options.height);
    let path = std::env::temp_dir().join(format!("limber-bench-{}.mp4", std::process::id()));
    let mut video = Mp4Video::create(&path, w, h, env.dt())?;
    let lines = [("step 0  return 0.0".to_string(), WHITE)];
    let clock = std::time::Instant::now();
    for s in &snapshots {
        let mut rgb = renderer.render(s)?.to_vec();
        draw_overlay(&mut rgb, w, h, &lines)?;
        video.push(&rgb)?;
    }
    video.finish()?;
    let video_fps = snapshots.len() as f64 / clock.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&path);
    Ok((render_fps, video_fps))
}
