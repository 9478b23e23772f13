use super::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

fn object(family: usize, mass: f64, friction: f64) -> Object {
    Object {
        family,
        scale: 1.0,
        rgb: [0.5, 0.5, 0.5],
        mass,
        friction,
    }
}

#[test]
fn every_family_compiles_and_the_splits_keep_their_shapes_and_hues() {
    for f in 0..FAMILIES {
        Push::new(&[object(f, 0.5, 0.5), object((f + 1) % FAMILIES, 0.5, 0.5)]).expect("a model");
    }
    let mut rng = StdRng::seed_from_u64(0);
    for test in [false, true] {
        for _ in 0..200 {
            let o = Object::sample(&mut rng, test);
            assert_eq!(HELD_OUT_FAMILIES.contains(&o.family), test, "{o:?}");
            assert!((0.8..1.2).contains(&o.scale) && (0.2..1.0).contains(&o.mass));
        }
    }
}

#[test]
fn layouts_start_the_objects_apart_and_away_from_the_goal() {
    let mut rng = StdRng::seed_from_u64(1);
    for _ in 0..200 {
        let l = Layout::sample(&mut rng);
        for (i, p) in l.poses.iter().enumerate() {
            assert!((p[0] - GOAL[0]).hypot(p[1] - GOAL[1]) >= 0.17);
            assert!(!pushed(&[[p[0], p[1]]; T]), "starts on the goal");
            for q in &l.poses[..i] {
                assert!((p[0] - q[0]).hypot(p[1] - q[1]) >= 0.12);
            }
        }
    }
}

/// How far object 0 slides in a second from 0.5 m/s with the arm still.
fn slide(mass: f64, friction: f64) -> f64 {
    let mut p = Push::new(&[object(0, mass, friction), object(1, 0.5, 0.5)]).unwrap();
    p.reset(&Layout {
        poses: [[0.2, -0.1, 0.0], [0.2, 0.2, 0.0]],
    });
    let dof = p.sim.joint_span(p.sim.id(Obj::Joint, "object0_x").unwrap()).1;
    p.sim.qvel_mut()[dof] = 0.5;
    for _ in 0..20 {
        p.step([0.0; ACT_DIM]).unwrap();
    }
    p.pose(0)[0] - 0.2
}

#[test]
fn a_sliding_object_goes_further_when_heavier_and_less_far_with_more_friction() {
    let base = slide(0.5, 0.5);
    assert!(base > 0.01 && base < 0.5, "slid {base} m");
    assert!(slide(1.0, 0.5) > base * 1.2, "mass has no effect");
    assert!(slide(0.5, 1.0) < base / 1.2, "friction has no effect");
}

#[test]
fn overlapping_objects_push_each_other_apart() {
    let mut p = Push::new(&[object(0, 0.5, 0.5), object(1, 0.5, 0.5)]).unwrap();
    p.reset(&Layout {
        poses: [[0.2, 0.0, 0.0], [0.26, 0.0, 0.0]],
    });
    for _ in 0..10 {
        p.step([0.0; ACT_DIM]).unwrap();
    }
    let gap = p.pose(1)[0] - p.pose(0)[0];
    assert!(gap > 0.08, "still {gap} m apart");
    let o = p.observation();
    assert_eq!(&o[OBJECTS_AT..OBJECTS_AT + 2], &p.pose(0)[..2]);
    assert_eq!(&o[OBJECTS_AT + 4..OBJECTS_AT + 6], &p.pose(1)[..2]);
}

#[test]
fn success_counts_steps_on_the_goal_not_necessarily_consecutive() {
    let off = [GOAL[0] + 0.2, GOAL[1]];
    let on = [GOAL[0] + 0.1, GOAL[1] + 0.05]; // 0.0125 m² from the goal
    let mut centres = vec![off; T];
    for i in 0..9 {
        centres[10 * i] = on;
    }
    assert!(!pushed(&centres), "9 steps");
    centres[95] = on;
    assert!(pushed(&centres), "10 steps, apart");
}

#[test]
fn the_arm_reaches_down_to_the_table_and_sweeps_an_object_away() {
    // The shoulder lift first (a few steps bring the hand down to the table), then the pan
    // sweeps the hand round the base at (0, −0.6).
    let drive = |t: usize| {
        [
            if t < 30 { 0.0 } else { 1.0 },
            if t < 6 { 1.0 } else { 0.0 },
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ]
    };
    let objects = [object(0, 0.5, 0.5), object(1, 0.5, 0.5)];
    let far = Layout {
        poses: [[-0.5, 0.3, 0.0], [0.0, 0.3, 0.0]],
    };
    let mut p = Push::new(&objects).unwrap();
    p.reset(&far);
    for t in 0..30 {
        p.step(drive(t)).unwrap();
    }
    let lowered = p.tip();
    assert!(lowered[2] < -0.25, "the hand stays {} m high", lowered[2]);
    // An object on the hand's circle, 0.3 rad round: the sweep meets it.
    let (radius, angle) = (
        lowered[0].hypot(lowered[1] + 0.6),
        (lowered[1] + 0.6).atan2(lowered[0]) + 0.3,
    );
    let on_the_sweep = [radius * angle.cos(), -0.6 + radius * angle.sin(), 0.0];
    p.reset(&Layout {
        poses: [on_the_sweep, [0.0, 0.3, 0.0]],
    });
    for t in 0..T {
        p.step(drive(t)).unwrap();
    }
    let moved = (p.pose(0)[0] - on_the_sweep[0]).hypot(p.pose(0)[1] - on_the_sweep[1]);
    assert!(moved > 0.05, "the object moved {moved} m");
    assert_eq!(&p.pose(1)[..2], &[0.0, 0.3], "the object off the sweep stays");
}

#[test]
fn a_saved_state_replays_the_same_future() {
    let mut p = Push::new(&[object(0, 0.5, 0.5), object(1, 0.5, 0.5)]).unwrap();
    p.reset(&Layout::sample(&mut StdRng::seed_from_u64(3)));
    let act = [0.3, 1.0, -0.2, 0.1, 0.0, -0.4, 0.2];
    for _ in 0..10 {
        p.step(act).unwrap();
    }
    let saved = p.state();
    let future = |p: &mut Push| {
        for _ in 0..20 {
            p.step(act).unwrap();
        }
        (p.tip(), p.pose(0), p.state())
    };
    let first = future(&mut p);
    p.set_state(&saved);
    assert_eq!(future(&mut p), first);
}

#[test]
fn hand_at_is_the_hand_those_angles_give_and_leaves_the_scene_as_it_was() {
    let mut p = Push::new(&[object(0, 0.5, 0.5), object(1, 0.5, 0.5)]).unwrap();
    p.reset(&Layout::sample(&mut StdRng::seed_from_u64(4)));
    for _ in 0..5 {
        p.step([0.5, 0.8, 0.1, -0.6, 0.0, -0.3, 0.0]).unwrap();
    }
    let (before, tip) = (p.state(), p.tip());
    let here: [f64; ACT_DIM] = std::array::from_fn(|i| p.observation()[i]);
    let [at, wrist] = p.hand_at(&here);
    assert_eq!(at, tip);
    let gap = (0..3).map(|i| (at[i] - wrist[i]).powi(2)).sum::<f64>().sqrt();
    assert!((gap - 0.1).abs() < 1e-9, "the wrist is {gap} m from the tip");
    // The elbow bent further draws the hand in toward the shoulder, and nothing else changed.
    let mut bent = here;
    bent[3] -= 0.5;
    let [moved, _] = p.hand_at(&bent);
    let reach = |t: [f64; 3]| t[0].hypot(t[1] + 0.6);
    assert!(reach(moved) < reach(tip) - 0.01, "{moved:?} vs {tip:?}");
    assert_eq!((p.state(), p.tip()), (before, tip));
}
