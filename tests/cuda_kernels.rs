//! Every CUDA kernel compiles with NVRTC, for Hopper (sm_90, the GPU
//! machine) and an older architecture (sm_80, Ampere: CUDA 13's NVRTC has
//! dropped sm_70), without a GPU. Where NVRTC
//! cannot be loaded the test says so and is skipped, except where
//! CLOTHBENCH_REQUIRE_NVRTC is set and not 0 (scripts/test.sh, so CI), where
//! it fails.

fn nvrtc_or_skip(test: &str) -> bool {
    match clothbench::cuda::nvrtc_available() {
        Ok(()) => true,
        Err(why) if std::env::var("CLOTHBENCH_REQUIRE_NVRTC").is_ok_and(|v| v != "0") => panic!("{test}: CLOTHBENCH_REQUIRE_NVRTC is set but {why}"),
        Err(why) => {
            eprintln!("SKIPPED {test}: {why}");
            false
        }
    }
}

/// CI compiles with the GPU machine's NVRTC (scripts/test.sh pins 13.0 and
/// sets CLOTHBENCH_EXPECT_NVRTC): a newer one accepted a kernel-scope lambda
/// that 13.0 refuses, so compiling here with another would hide that again.
#[test]
fn the_nvrtc_tested_is_the_gpu_machines() {
    if !nvrtc_or_skip("the_nvrtc_tested_is_the_gpu_machines") {
        return;
    }
    let Ok(expected) = std::env::var("CLOTHBENCH_EXPECT_NVRTC") else {
        eprintln!("SKIPPED the_nvrtc_tested_is_the_gpu_machines: CLOTHBENCH_EXPECT_NVRTC is not set (scripts/test.sh sets it)");
        return;
    };
    let (major, minor) = clothbench::cuda::nvrtc_version().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(format!("{major}.{minor}"), expected, "the NVRTC on the loader path is not the pinned one");
}

#[test]
fn every_cloth_kernel_compiles_for_hopper_and_ampere() {
    if !nvrtc_or_skip("every_cloth_kernel_compiles_for_hopper_and_ampere") {
        return;
    }
    for arch in ["compute_90", "compute_80"] {
        let ptx = clothbench::cuda::compile_cloth(arch).unwrap_or_else(|e| panic!("{e}"));
        let text = ptx.to_src();
        assert!(text.contains(&format!(".target sm_{}", &arch["compute_".len()..])), "{arch}: {}", &text[..text.len().min(400)]);
        for k in clothbench::cuda::CLOTH_KERNELS {
            assert!(text.contains(&format!(".entry {k}(")), "{arch}: no entry point `{k}` in the PTX");
        }
    }
}

#[test]
fn every_bvh_kernel_compiles_for_hopper_and_ampere() {
    if !nvrtc_or_skip("every_bvh_kernel_compiles_for_hopper_and_ampere") {
        return;
    }
    for arch in ["compute_90", "compute_80"] {
        let text = clothbench::cuda::compile_bvh(arch).unwrap_or_else(|e| panic!("{e}")).to_src();
        for k in clothbench::cuda::BVH_KERNELS {
            assert!(text.contains(&format!(".entry {k}(")), "{arch}: no entry point `{k}` in the PTX");
        }
    }
}

/// The BVH kernels round as the CPU build of their headers (-ffp-contract=off)
/// that tests/cuda_bvh.rs checks: no multiply-add contracted into an FMA, so
/// the watertight ray-triangle test's shared edges stay watertight on the GPU.
#[test]
fn bvh_kernels_are_compiled_without_contracted_multiply_adds() {
    if !nvrtc_or_skip("bvh_kernels_are_compiled_without_contracted_multiply_adds") {
        return;
    }
    let text = clothbench::cuda::compile_bvh("compute_90").unwrap_or_else(|e| panic!("{e}")).to_src();
    let fmas: Vec<&str> = text.lines().filter(|l| l.trim_start().starts_with("fma.")).take(3).collect();
    assert!(fmas.is_empty(), "bvh.cu's PTX has contracted multiply-adds, e.g. {fmas:?}");
    // The check itself can fail: the cloth kernels, compiled with NVRTC's default, contract.
    let cloth = clothbench::cuda::compile_cloth("compute_90").unwrap_or_else(|e| panic!("{e}")).to_src();
    assert!(cloth.lines().any(|l| l.trim_start().starts_with("fma.")), "the cloth kernels' PTX has no FMA: the check above proves nothing");
}

/// `block_steps` runs with up to 1024 threads a block: its PTX says so
/// (`.maxntid`), so the compiler never gives it more registers than such a
/// block can have (a launch would then fail on the GPU).
#[test]
fn block_steps_declares_the_block_size_it_is_launched_with() {
    if !nvrtc_or_skip("block_steps_declares_the_block_size_it_is_launched_with") {
        return;
    }
    let text = clothbench::cuda::compile_cloth("compute_90").unwrap_or_else(|e| panic!("{e}")).to_src();
    let entry = text.find(".entry block_steps(").expect("block_steps in the PTX");
    let body = &text[entry..];
    let header = &body[..body.find('{').expect("a kernel body")];
    assert!(header.contains(".maxntid 1024"), "block_steps' PTX header declares no 1024-thread bound: {header}");
}

/// A kernel that does not compile gives NVRTC's log with the line, not a panic.
#[test]
fn a_kernel_that_does_not_compile_reports_nvrtcs_log() {
    if !nvrtc_or_skip("a_kernel_that_does_not_compile_reports_nvrtcs_log") {
        return;
    }
    let opts = cudarc::nvrtc::CompileOptions { arch: Some("compute_90"), ..Default::default() };
    let err = cudarc::nvrtc::compile_ptx_with_opts("extern \"C\" __global__ void k() { undeclared(); }", opts).err().expect("must not compile");
    assert!(format!("{err:?}").contains("undeclared"), "{err:?}");
}
