//! MuJoCo is linked from the PyPI wheel and runs without LD_LIBRARY_PATH.

use envs::mujoco::{linked_version, load_xml, MUJOCO_VERSION};

#[test]
fn linked_library_is_the_pinned_version_and_simulates() {
    assert_eq!(linked_version(), MUJOCO_VERSION);
    let xml = r#"<mujoco><option timestep="0.01"/><worldbody>
        <body name="ball" pos="0 0 1"><freejoint/><geom type="sphere" size="0.1" mass="1"/></body>
        </worldbody></mujoco>"#;
    let model = load_xml(xml, "a falling ball").unwrap();
    let mut data = model.make_data();
    for _ in 0..10 {
        data.step();
    }
    // Free fall for 0.1 s under semi-implicit Euler: z = 1 − g·dt²·n(n+1)/2.
    let z = data.qpos()[2];
    let expected = 1.0 - 9.81 * 0.01f64.powi(2) * 55.0;
    assert!((z - expected).abs() < 1e-9, "z = {z}, expected {expected}");
    assert!(load_xml(
        "<mujoco><worldbody><geom type='nonsense'/></worldbody></mujoco>",
        "a broken model"
    )
    .unwrap_err()
    .to_string()
    .contains("a broken model"));
}
