// Bakes the git revision into the binary for self-describing recordings,
// and compiles the CUDA kernels' header for the CPU (tests).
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

    // The CUDA kernels' arithmetic (kernels/cloth/cloth.cuh) compiled for the CPU
    // behind a C ABI, for tests/cuda_arithmetic.rs to compare with the Rust
    // reference. Linked into the library's archive; only the tests call it.
    println!("cargo:rerun-if-changed=kernels/cloth/cloth.cuh");
    println!("cargo:rerun-if-changed=kernels/bvh/bvh.cuh");
    println!("cargo:rerun-if-changed=kernels/bvh/rays.cuh");
    println!("cargo:rerun-if-changed=kernels/bvh/proximity.cuh");
    println!("cargo:rerun-if-changed=kernels/cloth/tile.cuh");
    println!("cargo:rerun-if-changed=kernels/bvh/skin.cuh");
    println!("cargo:rerun-if-changed=kernels/host_check.cpp");
    cc::Build::new()
        .cpp(true)
        .file("kernels/host_check.cpp")
        .include("kernels/cloth")
        .include("kernels/bvh")
        .flag_if_supported("-std=c++17")
        .flag_if_supported("-ffp-contract=off")
        .warnings(true)
        .compile("clothbench_cuda_host_check");
}
