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
    let root = git(&["rev-parse", "--show-toplevel"]).unwrap_or_default();
    let top = |file: &str| format!("{root}/{file}");
    // The build is not that commit's when what is compiled in differs from it: the sources, the
    // manifests and lock, the embedded assets, tracked or new. Tests, docs and configs are not compiled in, and a
    // results page regenerated while a study runs must not mark its binary as changed.
    // (Pathspecs from the top: a build script runs in its crate's folder.)
    let compiled = [
        ":(top,glob)src/**",
        ":(top,glob)*/src/**",
        ":(top,glob)*/build.rs",
        ":(top,glob)*/assets/**",
        ":(top,glob)**/Cargo.toml",
        ":(top)Cargo.lock",
    ];
    let dirty = git(&[&["status", "--porcelain", "--untracked-files=all", "--"][..], &compiled].concat())
        .is_some_and(|s| !s.is_empty());
    // Cargo reruns this script when a compiled-in file changes (not only on a commit), so an
    // edit is never built under the clean commit's name.
    for file in git(&[&["ls-files", "--full-name", "--"][..], &compiled].concat())
        .unwrap_or_default()
        .lines()
    {
        println!("cargo:rerun-if-changed={}", top(file));
    }
    println!(
        "cargo:rustc-env=LIMBER_COMMIT={commit}{}",
        if dirty { "+changes" } else { "" }
    );
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        println!("cargo:rerun-if-changed={dir}/HEAD");
        println!("cargo:rerun-if-changed={dir}/index");
    }
}
