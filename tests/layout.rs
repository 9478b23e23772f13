//! The source layout's bars, checked by `scripts/source_layout.py`: no source file outside tests
//! over 600 lines, no import circle between source files but the two the design allows.

use std::path::{Path, PathBuf};
use std::process::Command;

fn check(root: &Path) -> (bool, String) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/source_layout.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(root)
        .output()
        .expect("run python3");
    (out.status.success(), String::from_utf8(out.stdout).unwrap())
}

#[test]
fn the_sources_keep_their_layout() {
    let (ok, problems) = check(Path::new(env!("CARGO_MANIFEST_DIR")));
    assert!(ok, "{problems}");
}

#[test]
fn the_layout_check_finds_a_circle_and_a_long_file() {
    let root: PathBuf = std::env::temp_dir().join(format!("limber-layout-{}", std::process::id()));
    let src = root.join("adapt/src");
    std::fs::create_dir_all(src.join("eval")).unwrap();
    std::fs::write(src.join("lib.rs"), "mod a;\nmod b;\nmod eval;\n").unwrap();
    std::fs::write(src.join("a.rs"), "use crate::b::B;\npub struct A;\n").unwrap();
    std::fs::write(src.join("b.rs"), "use crate::a::A;\npub struct B;\n").unwrap();
    // A parent and a child that import each other, through a grouped import (a re-export alone
    // is an alias, not an import).
    std::fs::write(
        src.join("eval/mod.rs"),
        "mod plan;\npub use plan::Plan;\npub struct Spec;\npub fn plan() -> plan::Plan {\n    plan::Plan\n}\n",
    )
    .unwrap();
    std::fs::write(src.join("eval/plan.rs"), "use super::{Spec};\npub struct Plan;\n").unwrap();
    std::fs::write(src.join("long.rs"), "\n".repeat(601)).unwrap();
    let (ok, problems) = check(&root);
    assert!(!ok);
    assert!(problems.contains("an import circle between a, b"), "{problems}");
    assert!(
        problems.contains("an import circle between eval, eval::plan"),
        "{problems}"
    );
    assert!(problems.contains("long.rs: 601 lines"), "{problems}");
    std::fs::remove_dir_all(&root).unwrap();
}
