//! The repository's own checks, each a script in `scripts/` that a person can run too: the source
//! layout (no source file outside tests over 600 lines, no import circle between source files but
//! the two the design allows: `source_layout.py`), the documentation's links (every relative link,
//! image and `#anchor` in the Markdown resolves: `check_links.py`), the documented commands
//! (every `limber …` line of an sh block still parses: `check_commands.py`), and the generated
//! references (the command line's and the config's, as the binary prints them).

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `scripts/NAME ARGS… root`: whether it passed, and what it printed.
fn script_with(name: &str, args: &[&str], root: &Path) -> (bool, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts").join(name);
    let out = Command::new("python3")
        .arg(path)
        .args(args)
        .arg(root)
        .output()
        .expect("run python3");
    (out.status.success(), String::from_utf8(out.stdout).unwrap())
}

/// Runs `scripts/NAME` on `root`.
fn script(name: &str, root: &Path) -> (bool, String) {
    script_with(name, &[], root)
}

#[test]
fn the_sources_keep_their_layout() {
    let (ok, problems) = script("source_layout.py", Path::new(env!("CARGO_MANIFEST_DIR")));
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
    let (ok, problems) = script("source_layout.py", &root);
    assert!(!ok);
    assert!(problems.contains("an import circle between a, b"), "{problems}");
    assert!(
        problems.contains("an import circle between eval, eval::plan"),
        "{problems}"
    );
    assert!(problems.contains("long.rs: 601 lines"), "{problems}");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn every_link_in_the_docs_resolves() {
    let (ok, problems) = script("check_links.py", Path::new(env!("CARGO_MANIFEST_DIR")));
    assert!(ok, "{problems}");
}

#[test]
fn the_link_check_names_a_missing_file_and_a_missing_anchor() {
    let root = std::env::temp_dir().join(format!("limber-links-{}", std::process::id()));
    std::fs::create_dir_all(root.join("guides")).unwrap();
    std::fs::write(
        root.join("README.md"),
        "# Top\n\n[fine](guides/b.md#the-part) [gone](guides/c.md)\n\n```sh\n[not a link](nowhere.md)\n```\n[bad anchor](guides/b.md#nope) [web](https://example.org/x)\n",
    )
    .unwrap();
    std::fs::write(
        root.join("guides/b.md"),
        "# B\n\n## The part\n\n[back](../README.md#top)\n",
    )
    .unwrap();
    let (ok, problems) = script("check_links.py", &root);
    assert!(!ok);
    assert_eq!(
        problems.lines().collect::<Vec<_>>(),
        [
            "README.md:3: guides/c.md: no such file",
            "README.md:8: guides/b.md#nope: no heading with that anchor"
        ],
        "{problems}"
    );
    std::fs::remove_dir_all(&root).unwrap();
}

/// Asserts that the committed page `page` is what `limber ARGS` prints, and holds `needles`.
fn generated_page(args: &[&str], page: &str, needles: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_limber")).args(args).output().unwrap();
    assert!(out.status.success());
    let generated = String::from_utf8(out.stdout).unwrap();
    let committed = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(page)).unwrap();
    assert!(
        generated == committed,
        "{page} is not what `limber {}` prints; regenerate it: limber {} > {page}",
        args.join(" "),
        args.join(" ")
    );
    for needle in needles {
        assert!(committed.contains(needle), "{page}: {needle}");
    }
}

#[test]
fn the_command_line_reference_is_the_command_lines_own() {
    // Every subcommand and flag is in it.
    generated_page(
        &["cli-reference"],
        "docs/reference/cli.md",
        &[
            "## `limber eval`",
            "--train-seeds",
            "--trained-only",
            "## `limber imitate train`",
        ],
    );
}

#[test]
fn the_config_reference_is_what_the_config_types_say() {
    generated_page(
        &["config", "reference"],
        "docs/reference/config.md",
        &[
            "`rule.loss_steps`",
            "`train.recent_weight`",
            "`mpc.filter.jerk`",
            "`eval.inner_steps`",
        ],
    );
}

/// Runs `scripts/check_commands.py` with this build's binary on `root`.
fn check_commands(root: &Path) -> (bool, String) {
    script_with("check_commands.py", &[env!("CARGO_BIN_EXE_limber")], root)
}

#[test]
fn every_documented_command_still_parses() {
    let (ok, problems) = check_commands(Path::new(env!("CARGO_MANIFEST_DIR")));
    assert!(ok, "{problems}");
}

#[test]
fn the_command_check_names_a_flag_the_command_line_does_not_have() {
    let root = std::env::temp_dir().join(format!("limber-commands-{}", std::process::id()));
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(
        root.join("README.md"),
        "```sh\nlimber eval --tasks a --seeds 2   # fine\nRAYON_NUM_THREADS=1 limber train --preset quick \\\n  --no-such-flag\nlimber tasks | head\n```\n\nlimber eval --not-in-a-block\n",
    )
    .unwrap();
    let (ok, problems) = check_commands(&root);
    assert!(!ok);
    let lines: Vec<&str> = problems.lines().collect();
    assert_eq!(lines.len(), 1, "{problems}");
    assert!(
        lines[0].starts_with("README.md:3: limber train --preset quick --no-such-flag")
            && lines[0].contains("--no-such-flag"),
        "{problems}"
    );
    std::fs::remove_dir_all(&root).unwrap();
}
