// Bakes the git revision into the binary for self-describing recordings.
fn main() {
    println!("cargo:rerun-if-changed=.git/HEAD");
    println!("cargo:rerun-if-changed=.git/refs/heads");
    let rev = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|out| out.status.success())
        .map(|out| String::from_utf8_lossy(&out.stdout).trim().to_string())
        .filter(|rev| !rev.is_empty());
    let version = env!("CARGO_PKG_VERSION");
    if let Some(rev) = &rev {
        println!("cargo:rustc-env=CLOTHBENCH_GIT_REVISION={rev}");
    }
    // `clothbench --version` names the commit, so a binary carried to the GPU machine says what it is.
    let long = rev.map_or_else(|| format!("{version} (git revision unknown)"), |rev| format!("{version} ({rev})"));
    println!("cargo:rustc-env=CLOTHBENCH_VERSION={long}");
}
