//! The Python package's own tests (pytest, `python/tests`), run against this build: Gymnasium's
//! env checker on every env, Python rollouts and env replays equal to the command line's to the
//! bit, planners, errors, and `limber.ray`'s eval equal to the serial table on a local Ray
//! cluster, through a killed worker and across two nodes. `scripts/python_package.sh` builds and
//! installs the package first.

use std::path::Path;
use std::process::Command;

#[test]
fn the_python_package_passes_its_tests() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let setup = Command::new(root.join("scripts/python_package.sh"))
        .output()
        .expect("run scripts/python_package.sh");
    assert!(
        setup.status.success(),
        "python_package.sh failed: {}",
        String::from_utf8_lossy(&setup.stderr)
    );
    let python = String::from_utf8(setup.stdout).expect("a path");
    let tests = Command::new(python.trim())
        .args(["-m", "pytest", "python/tests", "-q", "-p", "no:cacheprovider"])
        .current_dir(root)
        .env("LIMBER_BIN", env!("CARGO_BIN_EXE_limber"))
        .output()
        .expect("run pytest");
    assert!(
        tests.status.success(),
        "pytest failed:\n{}\n{}",
        String::from_utf8_lossy(&tests.stdout),
        String::from_utf8_lossy(&tests.stderr)
    );
}
