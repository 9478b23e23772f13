//! Records the commit the crate is built at (`LIMBER_COMMIT`), so results can say which code
//! produced them; "unknown" outside a git checkout.

fn main() {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "--short=7", "HEAD"]).unwrap_or_else(|| "unknown".into());
    // Uncommitted changes to tracked files make the build not that commit's; the documentation
    // (docs/, Markdown) is never compiled in, and a results page regenerated while a study runs
    // must not mark its binary as changed. (Pathspecs from the top: a build script runs in its
    // crate's folder.)
    let dirty = git(&[
        "status",
        "--porcelain",
        "--untracked-files=no",
        "--",
        ":(top)",
        ":(top,exclude)docs",
        ":(top,exclude,glob)**/*.md",
    ])
    .is_some_and(|s| !s.is_empty());
    println!(
        "cargo:rustc-env=LIMBER_COMMIT={commit}{}",
        if dirty { "+changes" } else { "" }
    );
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        println!("cargo:rerun-if-changed={dir}/HEAD");
        println!("cargo:rerun-if-changed={dir}/index");
    }
}
