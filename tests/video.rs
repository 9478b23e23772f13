//! `limber rollout --video` as a user runs it: the MP4 read back by a demuxer and decoded frame by
//! frame by an H.264 decoder, the MCAP's `/camera` and `/scene` decoded with Foxglove's own
//! message types, the side-by-side comparison, and the one-line error without EGL.

use foxglove::messages::{CompressedImage, SceneUpdate};
use foxglove::Encode;
use prost::Message;
use std::path::{Path, PathBuf};
use std::process::Command;

const CHECKPOINT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/runlib/assets/demo/cheetah_gbac.safetensors"
);
/// 60 steps of the cheetah (dt 0.01 s) are 20 frames at 3 steps a frame (33 fps).
const STEPS: usize = 60;
const FRAMES: usize = 20;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("limber-video-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn rollout(out: &Path, extra: &[&str], env: &[(&str, &str)]) -> (bool, String) {
    let steps = STEPS.to_string();
    let mut args = vec![
        "rollout",
        "--checkpoint",
        CHECKPOINT,
        "--task",
        "c",
        "--steps",
        &steps,
        "--candidates",
        "200",
        "--horizon",
        "5",
        "--precision",
        "f32",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let o = Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(&args)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// Demuxes `path` and decodes every sample; returns (width, height, frames decoded).
fn decode_mp4(path: &Path) -> (u16, u16, usize, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap();
    let size = file.metadata().unwrap().len();
    let mut mp4 = mp4::Mp4Reader::read_header(std::io::BufReader::new(file), size).unwrap();
    let (&id, track) = mp4.tracks().iter().next().expect("a video track");
    let (w, h) = (track.width(), track.height());
    let annex_b = |nal: &[u8]| [&[0u8, 0, 0, 1][..], nal].concat();
    let mut stream = annex_b(track.sequence_parameter_set().unwrap());
    stream.extend(annex_b(track.picture_parameter_set().unwrap()));
    let mut decoder = openh264::decoder::Decoder::new().unwrap();
    let (mut frames, mut last) = (0, vec![]);
    for s in 1..=mp4.sample_count(id).unwrap() {
        let sample = mp4.read_sample(id, s).unwrap().unwrap();
        // 4-byte lengths back to start codes.
        let mut bytes = &sample.bytes[..];
        while !bytes.is_empty() {
            let n = u32::from_be_bytes(bytes[..4].try_into().unwrap()) as usize;
            stream.extend(annex_b(&bytes[4..4 + n]));
            bytes = &bytes[4 + n..];
        }
        if let Some(yuv) = decoder.decode(&stream).unwrap() {
            use openh264::formats::YUVSource;
            assert_eq!(yuv.dimensions(), (w as usize, h as usize));
            last = vec![0u8; w as usize * h as usize * 3];
            yuv.write_rgb8(&mut last);
            frames += 1;
        }
        stream.clear();
    }
    frames += decoder.flush_remaining().unwrap().len();
    (w, h, frames, last)
}

/// Every message of `topic` in an MCAP file, with its channel's schema (name, encoding, data).
fn messages(path: &Path, topic: &str) -> Vec<(String, String, Vec<u8>, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            let schema = m.channel.schema.as_ref().expect("a schema");
            (
                schema.name.clone(),
                schema.encoding.clone(),
                schema.data.to_vec(),
                m.data.to_vec(),
            )
        })
        .collect()
}

#[test]
fn rollout_video_plays_the_rollout_and_the_log_carries_camera_and_scene() {
    let out = temp("one");
    let (ok, err) = rollout(&out, &["--video", "--video-size", "160x120"], &[]);
    assert!(ok, "{err}");
    let (w, h, frames, last) = decode_mp4(&out.join("rollout.mp4"));
    assert_eq!((w, h, frames), (160, 120, FRAMES));
    let colours: std::collections::BTreeSet<_> = last.chunks(3).map(|p| [p[0] >> 4, p[1] >> 4, p[2] >> 4]).collect();
    assert!(colours.len() > 20, "the last decoded frame is nearly blank");

    let mcap = out.join("rollout.mcap");
    let official = CompressedImage::get_schema().unwrap();
    let camera = messages(&mcap, "/camera");
    assert_eq!(camera.len(), FRAMES);
    for (name, encoding, schema, data) in &camera {
        assert_eq!(
            (name.as_str(), encoding.as_str()),
            ("foxglove.CompressedImage", "protobuf")
        );
        assert_eq!(schema[..], official.data[..], "the schema is Foxglove's");
        let image = CompressedImage::decode(&data[..]).unwrap();
        assert_eq!(image.format, "jpeg");
        assert_eq!(image.data[..2], [0xff, 0xd8], "a JPEG");
    }
    let scene = messages(&mcap, "/scene");
    assert_eq!(scene.len(), FRAMES);
    assert_eq!(scene[0].0, "foxglove.SceneUpdate");
    assert_eq!(scene[0].2[..], SceneUpdate::get_schema().unwrap().data[..]);
    let updates: Vec<SceneUpdate> = scene.iter().map(|m| SceneUpdate::decode(&m.3[..]).unwrap()).collect();
    // The floor goes out once; the torso (a capsule: cylinder and two spheres) in every update.
    let floor = |u: &SceneUpdate| u.entities.iter().any(|e| e.id.ends_with(":floor"));
    assert!(floor(&updates[0]) && !updates[1..].iter().any(floor));
    let torso_x = |u: &SceneUpdate| {
        let e = u.entities.iter().find(|e| e.id.ends_with(":torso")).expect("the torso");
        assert_eq!((e.cylinders.len(), e.spheres.len()), (1, 2));
        e.cylinders[0].pose.as_ref().unwrap().position.as_ref().unwrap().x
    };
    assert_ne!(torso_x(&updates[0]), torso_x(&updates[FRAMES - 1]), "the torso moves");
}

#[test]
fn compare_renders_both_rules_side_by_side() {
    let out = temp("compare");
    let (ok, err) = rollout(
        &out,
        &["--compare", "mb,gbac", "--video", "--video-size", "160x120"],
        &[],
    );
    assert!(ok, "{err}");
    let (w, h, frames, _) = decode_mp4(&out.join("rollout.mp4"));
    assert_eq!((w, h, frames), (320, 120, FRAMES));
    for rule in ["mb", "gbac"] {
        assert_eq!(
            messages(&out.join(rule).join("rollout.mcap"), "/camera").len(),
            FRAMES,
            "{rule}"
        );
    }
}

#[test]
fn without_egl_video_fails_at_once_and_the_rest_still_runs() {
    // libglvnd finds no EGL vendor library in a folder that does not exist.
    // (No backtrace: a user's shell prints the error alone.)
    let no_egl = [("__EGL_VENDOR_LIBRARY_DIRS", "/nonexistent"), ("RUST_BACKTRACE", "0")];
    let out = temp("no-egl");
    let (ok, err) = rollout(&out, &["--video"], &no_egl);
    assert!(!ok);
    assert!(err.contains("libegl1 libegl-mesa0 libgl1-mesa-dri"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(!out.join("rollout.mcap").exists(), "no rollout ran");
    let (ok, err) = rollout(&out, &[], &no_egl);
    assert!(ok, "{err}");
    assert!(out.join("rollout.mcap").exists());
}

#[test]
fn bench_render_measures_the_reaching_camera() {
    let o = Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(["bench", "render", "--reach", "--frames", "20", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(line["env"], "reach");
    let fps = line["80x64"]["render_fps"].as_f64().unwrap();
    assert!(fps.is_finite() && fps > 0.0, "{line}");
}
