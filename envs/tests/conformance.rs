//! Conformance with the official MuJoCo Python bindings (mujoco==3.17.0, installed into
//! .mujoco/venv by scripts/python_env.sh): our XMLs, stepped with the same controls from the same
//! state, give the same qpos/qvel trajectories to 1e-9.

use envs::perturb::{Perturbation, Schedule, Terrain};
use envs::{Env, EnvKind};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn python() -> String {
    let out = Command::new(root().join("scripts/python_env.sh"))
        .output()
        .expect("run scripts/python_env.sh");
    assert!(
        out.status.success(),
        "python_env.sh failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

#[test]
fn trajectories_match_the_python_bindings() {
    let python = python();
    let cases = [
        (EnvKind::Cheetah, Perturbation::DisabledJoint { joint: 3 }, None),
        (EnvKind::CheetahSlope, Perturbation::Terrain(Terrain::hill()), None),
        (
            EnvKind::CheetahPier,
            Perturbation::PierBlocks {
                damping: vec![0.5, 9.0, 2.0, 7.0, 1.0, 8.0, 3.0, 6.0],
                friction: vec![0.3, 0.7, 0.4, 0.8, 0.25, 0.6, 0.5, 0.35],
            },
            None,
        ),
        (
            EnvKind::Ant,
            Perturbation::CrippledLeg { leg: 3, shrink: true },
            Some("init"),
        ),
        (EnvKind::Arm, Perturbation::ObjectForce { g: 1.5 }, Some("init")),
    ];
    for (kind, perturbation, key) in cases {
        let mut env = Env::new(kind).unwrap();
        env.set_schedule(Schedule::Fixed(perturbation.clone()));
        env.reset(5).unwrap();
        let (qpos0, qvel0) = (env.qpos().to_vec(), env.qvel().to_vec());
        let mut rng = StdRng::seed_from_u64(1);
        let (mut ctrl, mut qpos, mut qvel) = (vec![], vec![], vec![]);
        for _ in 0..300 {
            let a: Vec<f64> = (0..env.act_dim()).map(|_| rng.random_range(-1.0..1.0)).collect();
            env.step(&a).unwrap();
            ctrl.push(env.ctrl().to_vec());
            qpos.push(env.qpos().to_vec());
            qvel.push(env.qvel().to_vec());
        }
        let mut p = serde_json::to_value(&perturbation).unwrap();
        if let Perturbation::Terrain(t) = &perturbation {
            p["elevations"] = json!(t.elevations());
        }
        let job = json!({
            "xml": root().join("envs/assets").join(kind.asset()),
            "key": key,
            "perturbation": p,
            "qpos": qpos0,
            "qvel": qvel0,
            "ctrl": ctrl,
        });
        let mut child = Command::new(&python)
            .arg(root().join("scripts/conformance.py"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(job.to_string().as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{kind}: {}", String::from_utf8_lossy(&out.stderr));
        let reference: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(reference["version"], "3.17.0");
        let mut worst = 0.0f64;
        for (name, ours) in [("qpos", &qpos), ("qvel", &qvel)] {
            let theirs: Vec<Vec<f64>> = serde_json::from_value(reference[name].clone()).unwrap();
            assert_eq!(theirs.len(), ours.len());
            for (t, (a, b)) in ours.iter().zip(&theirs).enumerate() {
                for (i, (x, y)) in a.iter().zip(b).enumerate() {
                    assert!(
                        (x - y).abs() <= 1e-9,
                        "{kind}: {name}[{i}] at step {t}: limber {x} vs python {y}"
                    );
                    worst = worst.max((x - y).abs());
                }
            }
        }
        eprintln!("{kind}: 300 steps, max |limber - python| = {worst:e}");
    }
}
