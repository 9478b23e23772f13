//! The reaching domain in MuJoCo: kinematics as the MJCF states them, torques that move the arm,
//! targets that go where the layout puts them.

use envs::reach::{Layout, Reach, ACT_DIM, T};

fn layout(qpos: [f64; 2]) -> Layout {
    Layout {
        targets: [[0.2, 0.0], [0.0, 0.2], [-0.15, -0.1]],
        colors: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        qpos,
    }
}

#[test]
fn fingertip_follows_the_links() {
    let mut reach = Reach::new().unwrap();
    for q in [[0.0, 0.0], [1.0, -0.5], [-2.5, 2.0]] {
        reach.reset(&layout(q));
        let tip = reach.tip();
        let want = [
            0.15 * q[0].cos() + 0.14 * (q[0] + q[1]).cos(),
            0.15 * q[0].sin() + 0.14 * (q[0] + q[1]).sin(),
        ];
        assert!(
            (tip[0] - want[0]).abs() < 1e-9 && (tip[1] - want[1]).abs() < 1e-9,
            "{q:?}: {tip:?} vs {want:?}"
        );
        let obs = reach.observation();
        assert_eq!(&obs[..4], &[q[0].cos(), q[0].sin(), q[1].cos(), q[1].sin()]);
        assert_eq!(&obs[4..6], &tip);
        assert_eq!(&obs[6..], &[0.2, 0.0, 0.0, 0.2, -0.15, -0.1]);
    }
}

#[test]
fn torque_turns_the_joints_and_the_arm_settles() {
    let mut reach = Reach::new().unwrap();
    reach.reset(&layout([0.0, 0.0]));
    for _ in 0..10 {
        reach.step([1.0, -1.0]).unwrap();
    }
    let [q0, q1] = reach.qpos();
    assert!(q0 > 0.3 && q1 < -0.3, "full torque for 0.5 s: {q0}, {q1}");
    for _ in 0..(T - 10) {
        reach.step([0.0; ACT_DIM]).unwrap();
    }
    let v = reach.qvel();
    assert!(v[0].abs() < 0.05 && v[1].abs() < 0.05, "damped to rest: {v:?}");
    let saved = reach.state();
    reach.step([0.5, 0.5]).unwrap();
    let after = reach.state();
    reach.set_state(saved);
    reach.step([0.5, 0.5]).unwrap();
    assert_eq!(reach.state(), after, "set_state restores the arm exactly");
}
