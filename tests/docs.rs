//! The documentation holds: every relative link and image in the repository's Markdown resolves
//! to a file, and every `#anchor` to a heading (`scripts/check_links.py`); the command-line
//! reference is the command line's own.

use std::path::Path;
use std::process::Command;

fn check(root: &Path) -> (bool, String) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/check_links.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(root)
        .output()
        .expect("run python3");
    (out.status.success(), String::from_utf8(out.stdout).unwrap())
}

#[test]
fn every_link_in_the_docs_resolves() {
    let (ok, problems) = check(Path::new(env!("CARGO_MANIFEST_DIR")));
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
    let (ok, problems) = check(&root);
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

#[test]
fn the_command_line_reference_is_the_command_lines_own() {
    let out = Command::new(env!("CARGO_BIN_EXE_limber"))
        .arg("cli-reference")
        .output()
        .unwrap();
    assert!(out.status.success());
    let generated = String::from_utf8(out.stdout).unwrap();
    let committed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/reference/cli.md")).unwrap();
    assert!(
        generated == committed,
        "docs/reference/cli.md is not what the command line says; regenerate it: limber cli-reference > docs/reference/cli.md"
    );
    // Every subcommand and flag is in it.
    for needle in [
        "## `limber eval`",
        "--train-seeds",
        "--trained-only",
        "## `limber imitate train`",
    ] {
        assert!(committed.contains(needle), "{needle}");
    }
}
