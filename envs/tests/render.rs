//! MuJoCo's offscreen renderer on every env: frames show the scene, follow the state, keep the
//! perturbation's colours; the scene's geoms follow the state too.

use envs::render::{Camera, RenderOptions, Renderer, Scene, Shape, Snapshot};
use envs::{Env, EnvKind, Perturbation, Schedule};

const W: usize = 160;
const H: usize = 120;

fn options(camera: Camera) -> RenderOptions {
    RenderOptions {
        width: W,
        height: H,
        camera,
        shadows: false,
    }
}

/// Distinct colours in a frame: a blank or one-colour picture has very few.
fn colours(rgb: &[u8]) -> usize {
    let mut seen: Vec<[u8; 3]> = rgb.chunks(3).map(|p| [p[0] & 0xf0, p[1] & 0xf0, p[2] & 0xf0]).collect();
    seen.sort();
    seen.dedup();
    seen.len()
}

/// Pixels of the disabled-joint red (0.9, 0.1, 0.1), allowing for shading.
fn red(rgb: &[u8]) -> usize {
    rgb.chunks(3)
        .filter(|p| p[0] > 120 && (p[1] as u32) * 3 < p[0] as u32 && (p[2] as u32) * 3 < p[0] as u32)
        .count()
}

fn changed_pixels(a: &[u8], b: &[u8]) -> usize {
    a.chunks(3).zip(b.chunks(3)).filter(|(p, q)| p != q).count()
}

/// `steps` of a fixed gait from reset.
fn advance(env: &mut Env, steps: usize) {
    let a: Vec<f64> = (0..env.act_dim())
        .map(|i| if i % 2 == 0 { 0.8 } else { -0.6 })
        .collect();
    for _ in 0..steps {
        env.step(&a).unwrap();
    }
}

/// The arm's object above the table (at reset it is below the table's plane).
fn lift(env: &mut Env) {
    let mut a = vec![0.0; 7];
    a[3] = -1.0;
    for _ in 0..30 {
        env.step(&a).unwrap();
    }
}

#[test]
fn every_env_renders_a_scene_that_follows_the_state() {
    for kind in EnvKind::ALL {
        let mut env = Env::new(kind).unwrap();
        env.reset(0).unwrap();
        let mut r = Renderer::new(&env, &options(Camera::Auto)).unwrap();
        let first = r.render(&Snapshot::of(&env)).unwrap().to_vec();
        assert_eq!(first.len(), W * H * 3);
        assert!(
            colours(&first) > 20,
            "{kind}: a blank frame ({} colours)",
            colours(&first)
        );
        advance(&mut env, 20);
        let later = r.render(&Snapshot::of(&env)).unwrap().to_vec();
        assert!(
            changed_pixels(&first, &later) > W * H / 100,
            "{kind}: the frame did not change after 20 steps"
        );
        // The same snapshot again gives the same picture: the renderer keeps no state of its own.
        env.reset(0).unwrap();
        assert_eq!(r.render(&Snapshot::of(&env)).unwrap(), &first[..], "{kind}");
    }
}

#[test]
fn the_disabled_joint_is_red_in_the_frame() {
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    env.reset(0).unwrap();
    let mut r = Renderer::new(&env, &RenderOptions::default()).unwrap();
    let plain = red(r.render(&Snapshot::of(&env)).unwrap());
    env.set_schedule(Schedule::Fixed(Perturbation::DisabledJoint { joint: 3 }));
    env.reset(0).unwrap();
    let disabled = red(r.render(&Snapshot::of(&env)).unwrap());
    assert!(
        disabled > plain + 20,
        "red pixels: {plain} unperturbed, {disabled} with fthigh disabled"
    );
}

#[test]
fn the_arm_force_is_drawn_as_an_arrow() {
    let mut env = Env::new(EnvKind::Arm).unwrap();
    env.reset(0).unwrap();
    lift(&mut env);
    let mut r = Renderer::new(&env, &RenderOptions::default()).unwrap();
    let none = r.render(&Snapshot::of(&env)).unwrap().to_vec();
    env.set_schedule(Schedule::Fixed(Perturbation::ObjectForce { g: 2.0 }));
    env.reset(0).unwrap();
    lift(&mut env);
    let pushed = r.render(&Snapshot::of(&env)).unwrap().to_vec();
    // The arrow is orange (1, 0.5, 0): count strongly orange pixels.
    let orange = |rgb: &[u8]| {
        rgb.chunks(3)
            .filter(|p| p[0] > 150 && p[1] > 50 && p[1] < 170 && (p[2] as u32) * 4 < p[1] as u32)
            .count()
    };
    assert!(
        orange(&pushed) > orange(&none) + 10,
        "{} vs {}",
        orange(&pushed),
        orange(&none)
    );
}

#[test]
fn a_camera_the_model_lacks_is_named() {
    let env = Env::new(EnvKind::Arm).unwrap();
    let e = Renderer::new(&env, &options(Camera::Named("overhead".into())))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("'overhead'") && e.contains("arm"), "{e}");
}

#[test]
fn scene_geoms_follow_the_state_and_show_the_terrain() {
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    env.reset(0).unwrap();
    let mut scene = Scene::new(&env);
    let before = scene.geoms(&Snapshot::of(&env)).unwrap();
    let torso = |g: &[envs::render::SceneGeom]| g.iter().find(|g| g.name == "torso").unwrap().pos[0];
    let x0 = torso(&before);
    assert!(before
        .iter()
        .any(|g| g.name == "floor" && g.fixed && g.shape == Shape::Plane));
    advance(&mut env, 30);
    let after = scene.geoms(&Snapshot::of(&env)).unwrap();
    let com = env.qpos()[0];
    assert!(
        (torso(&after) - x0 - com).abs() < 0.2,
        "torso x {} vs rootx {com}",
        torso(&after)
    );

    let mut slope = Env::new(EnvKind::CheetahSlope).unwrap();
    slope.set_schedule(Schedule::Fixed(Perturbation::Terrain(envs::Terrain::steep())));
    slope.reset(0).unwrap();
    let geoms = Scene::new(&slope).geoms(&Snapshot::of(&slope)).unwrap();
    let terrain = geoms
        .iter()
        .find_map(|g| match &g.shape {
            Shape::HeightField { data, .. } => Some(data.clone()),
            _ => None,
        })
        .expect("a height field");
    assert!(
        terrain.iter().any(|&h| h > 0.0),
        "the steep slope's elevations are in the scene"
    );
}

#[test]
fn the_reach_camera_sees_the_targets_in_their_colours_and_the_arm_move() {
    use envs::reach::Layout;
    use envs::render::ReachCamera;
    let mut cam = match ReachCamera::new(80, 64) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    let layout = Layout {
        targets: [[0.2, 0.0], [0.0, 0.2], [-0.15, -0.1]],
        colors: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        qpos: [0.0, 0.0],
    };
    let a = cam.render(&layout, [-1.5, 0.5, 0.0, 0.0]).unwrap().to_vec();
    assert_eq!(a.len(), 80 * 64 * 3);
    // The pixel where each target is drawn has that target's colour as its strongest channel.
    // Camera `top`: x to the right, y up, the arena's centre in the middle of the picture.
    for (t, channel) in layout.targets.iter().zip([0, 1, 2]) {
        let half_width = 0.62 * (52f64.to_radians() / 2.0).tan() * 80.0 / 64.0;
        let px = ((t[0] / half_width + 1.0) / 2.0 * 80.0) as usize;
        let py = ((1.0 - t[1] / (half_width * 64.0 / 80.0)) / 2.0 * 64.0) as usize;
        let rgb = &a[(py * 80 + px) * 3..(py * 80 + px) * 3 + 3];
        let strongest = (0..3).max_by_key(|&c| rgb[c]).unwrap();
        assert_eq!(strongest, channel, "target {t:?} at pixel ({px}, {py}) is {rgb:?}");
    }
    let b = cam.render(&layout, [1.5, -0.5, 0.0, 0.0]).unwrap().to_vec();
    let changed = a.chunks(3).zip(b.chunks(3)).filter(|(p, q)| p != q).count();
    assert!(changed > 20, "moving the arm changes {changed} pixels");
}
