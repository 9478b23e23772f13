//! The task suite: the training distribution of each env and the thesis' test tasks (a)–(m)
//! (Finn 2018, ch. 6.1; reference/grbal.md §2.2 and §3.7).

use crate::env::EnvKind;
use crate::perturb::{Distribution, Perturbation, Schedule, Terrain};
use serde::Serialize;

/// Where a test task sits relative to its env's training distribution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Relation {
    /// Its perturbations are ones training samples.
    Inside,
    /// The same family and range, but a configuration training never produces.
    Novel,
    /// Beyond the training range (extrapolation).
    Outside,
}

/// The thesis' figure groups.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    NovelStatic,
    Changing,
    Extrapolation,
}

/// One test task.
#[derive(Clone, Debug, Serialize)]
pub struct TestTask {
    pub id: char,
    pub env: EnvKind,
    pub description: &'static str,
    pub schedule: Schedule,
    pub relation: Relation,
    pub group: Group,
    /// Steps per rollout (thesis T).
    pub horizon: usize,
}

/// Rollout length of an env in the thesis (T in table B.1.5).
pub fn horizon(env: EnvKind) -> usize {
    match env {
        EnvKind::Ant | EnvKind::Arm => 500,
        _ => 1000,
    }
}

/// The distribution each training rollout samples its (fixed) perturbation from.
pub fn training(env: EnvKind) -> Distribution {
    match env {
        // bthigh (0) is never disabled in training: test (b) disables it.
        EnvKind::Cheetah => Distribution::DisabledJoint {
            joints: vec![1, 2, 3, 4, 5],
        },
        EnvKind::CheetahSlope => Distribution::TrainingTerrain,
        EnvKind::CheetahPier => Distribution::PierBlocks {
            damping: (0.0, 10.0),
            friction: (0.2, 0.8),
        },
        // Leg 3 is never crippled in training: test (i) cripples and shrinks it.
        EnvKind::Ant => Distribution::CrippledLeg {
            legs: vec![0, 1, 2],
            shrink: false,
        },
        EnvKind::Arm => Distribution::ObjectForce { g: (0.1, 2.0) },
    }
}

/// The thesis test tasks (a)–(m).
pub fn test_tasks() -> Vec<TestTask> {
    use Group::*;
    use Perturbation as P;
    use Relation::*;
    let joint = |joint| P::DisabledJoint { joint };
    let leg = |leg, shrink| P::CrippledLeg { leg, shrink };
    let fixed = Schedule::Fixed;
    let task = |id, env, description, schedule, relation, group| TestTask {
        id,
        env,
        description,
        schedule,
        relation,
        group,
        horizon: horizon(env),
    };
    vec![
        task(
            'a',
            EnvKind::Cheetah,
            "disable a joint seen in training (fthigh)",
            fixed(joint(3)),
            Inside,
            NovelStatic,
        ),
        task(
            'b',
            EnvKind::Cheetah,
            "disable an unseen joint (bthigh)",
            fixed(joint(0)),
            Outside,
            Extrapolation,
        ),
        task(
            'c',
            EnvKind::Cheetah,
            "switch disabled joint mid-rollout (bshin, then fshin at step 500)",
            Schedule::Switch {
                at: 500,
                before: joint(1),
                after: joint(4),
            },
            Inside,
            Changing,
        ),
        task(
            'd',
            EnvKind::CheetahSlope,
            "gentle upward slope",
            fixed(P::Terrain(Terrain::gentle())),
            Novel,
            NovelStatic,
        ),
        task(
            'e',
            EnvKind::CheetahSlope,
            "steep hill up and down",
            fixed(P::Terrain(Terrain::hill())),
            Novel,
            NovelStatic,
        ),
        task(
            'f',
            EnvKind::CheetahSlope,
            "steep upward slope",
            fixed(P::Terrain(Terrain::steep())),
            Outside,
            Extrapolation,
        ),
        task(
            'g',
            EnvKind::CheetahPier,
            "pier: one configuration of per-block damping and friction",
            fixed(P::PierBlocks {
                damping: vec![0.5, 9.0, 2.0, 7.0, 1.0, 8.0, 3.0, 6.0],
                friction: vec![0.3, 0.7, 0.4, 0.8, 0.25, 0.6, 0.5, 0.35],
            }),
            Novel,
            Changing,
        ),
        task(
            'h',
            EnvKind::Ant,
            "cripple a leg seen in training (leg 1)",
            fixed(leg(1, false)),
            Inside,
            NovelStatic,
        ),
        task(
            'i',
            EnvKind::Ant,
            "cripple an unseen leg, immobilized and shrunk (leg 3)",
            fixed(leg(3, true)),
            Outside,
            Extrapolation,
        ),
        task(
            'j',
            EnvKind::Ant,
            "cripple a leg mid-rollout (leg 0, then leg 2 at step 250)",
            Schedule::Switch {
                at: 250,
                before: leg(0, false),
                after: leg(2, false),
            },
            Inside,
            Changing,
        ),
        task(
            'k',
            EnvKind::Arm,
            "constant low force on the object (g = 0.2)",
            fixed(P::ObjectForce { g: 0.2 }),
            Inside,
            NovelStatic,
        ),
        task(
            'l',
            EnvKind::Arm,
            "force 3x the training maximum (g = 6)",
            fixed(P::ObjectForce { g: 6.0 }),
            Outside,
            Extrapolation,
        ),
        task(
            'm',
            EnvKind::Arm,
            "force resampled every 50 steps (g ~ U[0.1, 2])",
            Schedule::Resample {
                every: 50,
                from: training(EnvKind::Arm),
            },
            Inside,
            Changing,
        ),
    ]
}

/// A test task by letter.
pub fn test_task(id: char) -> Option<TestTask> {
    test_tasks().into_iter().find(|t| t.id == id)
}

/// The suite as a Markdown table (what `limber tasks` prints and docs/guides/envs.md shows).
pub fn markdown() -> String {
    let mut s =
        String::from("| task | env | perturbation | schedule | vs training | group |\n|---|---|---|---|---|---|\n");
    for t in test_tasks() {
        let schedule = match &t.schedule {
            Schedule::Fixed(_) => "fixed".to_string(),
            Schedule::Sampled(_) => "sampled at reset".to_string(),
            Schedule::Switch { at, .. } => format!("switch at step {at}"),
            Schedule::Resample { every, .. } => format!("resample every {every} steps"),
        };
        let rel = serde_json::to_value(t.relation).unwrap();
        let group = serde_json::to_value(t.group).unwrap();
        s += &format!(
            "| ({}) | {} | {} | {} | {} | {} |\n",
            t.id,
            t.env,
            t.description,
            schedule,
            rel.as_str().unwrap_or_default(),
            group.as_str().unwrap_or_default().replace('_', " ")
        );
    }
    s
}
