//! The technique registry, the stage vocabulary and the device-state
//! contract: the seams every technique plugs into.

mod common;
use clothbench::gpu::{DeviceNeeds, GpuContext};
use clothbench::model::Model;
use clothbench::registry::{self, TECHNIQUES};
use clothbench::scene::CollisionMethod;
use clothbench::technique::{step_from, Control, Stage, TechniqueError};
use common::*;

#[test]
fn the_registry_names_each_technique_once_and_holds_one_reference() {
    let mut names: Vec<_> = TECHNIQUES.iter().map(|t| t.name).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), TECHNIQUES.len(), "a name twice");
    let refs: Vec<_> = TECHNIQUES.iter().filter(|t| t.reference).collect();
    assert_eq!(refs.len(), 1);
    let r = registry::reference();
    for m in [CollisionMethod::Exact, CollisionMethod::Image, CollisionMethod::Rays] {
        assert!(r.supports(m), "the reference runs every method");
    }
    for t in TECHNIQUES {
        assert_eq!(t.state_on_device, t.device != DeviceNeeds::Host, "{}: state on a device iff it opens one", t.name);
        assert!(!t.collisions.is_empty(), "{}", t.name);
        if let Some(of) = t.ablation_of {
            assert!(registry::find(of).is_ok(), "{} is an ablation of unknown {of}", t.name);
        }
    }
    for paper in ["t1", "t2", "t3"] {
        assert!(registry::find(paper).is_ok(), "the paper's {paper}");
    }
}

#[test]
fn a_technique_with_one_collision_method_runs_it_whatever_the_scene_asks() {
    let t1 = registry::find("t1").unwrap();
    assert_eq!(t1.collision_for(CollisionMethod::Exact), CollisionMethod::Image);
    let t3 = registry::find("t3").unwrap();
    assert_eq!(t3.collision_for(CollisionMethod::Image), CollisionMethod::Rays);
    let cpu = registry::reference();
    assert_eq!(cpu.collision_for(CollisionMethod::Rays), CollisionMethod::Rays);
    // Asked for one it does not have, make refuses with the reason.
    let model = Model::build(&load("drop-sphere")).unwrap();
    let err = t1.make(&model, CollisionMethod::Rays).err().expect("t1 has no rays");
    assert!(matches!(err, TechniqueError::Unavailable { .. }) && err.to_string().contains("image"), "{err}");
}

#[test]
fn an_unknown_technique_lists_the_known_ones() {
    let err = registry::find("t9").unwrap_err().to_string();
    for t in TECHNIQUES {
        assert!(err.contains(t.name), "{err}");
    }
}

/// Guards against technique names matched as strings across the code (the
/// registry is the one place that knows what a technique is).
#[test]
fn technique_names_are_matched_only_in_the_registry() {
    let mut offenders = Vec::new();
    let mut stack = vec![std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/src"))];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") && !p.ends_with("registry.rs") {
                let text = std::fs::read_to_string(&p).unwrap();
                for (k, line) in text.lines().enumerate() {
                    for t in TECHNIQUES {
                        for pat in
                            [format!("== \"{}\"", t.name), format!("\"{}\" =>", t.name), format!("\"{}\" |", t.name), format!("make_technique(\"{}\"", t.name)]
                        {
                            if line.contains(&pat) {
                                offenders.push(format!("{}:{}: {}", p.display(), k + 1, line.trim()));
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(offenders.is_empty(), "technique names matched outside src/backends/registry.rs:\n{}", offenders.join("\n"));
}

#[test]
fn stage_names_round_trip_and_are_unique() {
    for s in Stage::ALL {
        assert_eq!(Stage::from_name(s.name()), Some(s));
    }
    let mut names: Vec<_> = Stage::ALL.iter().map(|s| s.name()).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), Stage::ALL.len());
}

/// The shared device cached per process is never handed to a technique
/// that needs more than it was opened with.
#[test]
fn a_device_needing_external_memory_is_never_the_plain_shared_one() {
    match GpuContext::shared_for(DeviceNeeds::WgpuExternalMemory) {
        Ok(g) => assert_eq!(g.opened_for, DeviceNeeds::WgpuExternalMemory),
        Err(e) => assert!(e.to_string().contains("external_memory"), "{e}"),
    }
    assert!(GpuContext::shared_for(DeviceNeeds::Host).is_err());
}

/// The device-state contract: nothing steps before `upload`; `download`
/// after a readback step hands out the positions detection saw.
#[test]
fn the_contract_refuses_a_step_before_upload_and_hands_out_detected_positions() {
    let model = Model::build(&load("drop-sphere")).unwrap();
    let mut cpu = registry::reference().make(&model, CollisionMethod::Exact).unwrap();
    let control = Control { body: Some(model.body.at(0.0).into()), body_moved: false, body_velocity: None, record_rays: false, readback: true };
    assert!(matches!(cpu.step(&model, &control), Err(TechniqueError::NoState { .. })));
    let mut s = model.initial_state();
    let mut next = s.clone();
    let mut contacts = Default::default();
    for _ in 0..5 {
        step_from(cpu.as_mut(), &model, &s, &mut next, &control, &mut contacts).unwrap();
        std::mem::swap(&mut s, &mut next);
    }
    assert_eq!(s.step, 5);
    assert_eq!(contacts.positions.len(), model.vertex_count());
    // Detection saw the positions before the response: free vertices moved on from there.
    assert!(contacts.positions.iter().zip(&s.x).all(|(p, x)| (*p - *x).length() < 0.1));
    // A step from an uploaded earlier state goes on from that state, not the held one.
    let mut again = model.initial_state();
    step_from(cpu.as_mut(), &model, &model.initial_state(), &mut again, &control, &mut contacts).unwrap();
    assert_eq!(again.step, 1);
}

/// A GPU test skips only where its technique is unavailable: no adapter, one
/// without what the technique needs, or one that gives no device (NVIDIA's
/// headless GL on the GPU machine: "Parent device is lost", which exited 5
/// where `t1` is simply not available there) is `Unavailable`; a device
/// that fails at its work is `Failed` (the test then fails).
#[test]
fn gpu_errors_skip_only_when_the_device_is_not_there() {
    use clothbench::gpu::GpuError;
    use clothbench::technique::TechniqueError;
    let no_adapter = GpuError::NoAdapter { backends: wgpu::Backends::VULKAN, hint: String::new(), reason: "none".into() };
    assert!(matches!(no_adapter.for_technique("t1"), TechniqueError::Unavailable { .. }));
    let missing = GpuError::Missing { what: "external memory".into(), reason: "no extension".into() };
    assert!(matches!(missing.for_technique("t2-shared"), TechniqueError::Unavailable { .. }));
    let no_device = GpuError::NoDevice { adapter: "NVIDIA H100 (Gl)".into(), reason: "Parent device is lost".into() };
    match no_device.for_technique("t1") {
        TechniqueError::Unavailable { reason, .. } => {
            assert!(reason.contains("could not give a device") && reason.contains("Parent device is lost"), "{reason}")
        }
        other => panic!("an adapter that gives no device leaves the technique unavailable: {other}"),
    }
    let device = GpuError::Device { adapter: "NVIDIA H100".into(), reason: "out of memory".into() };
    match device.for_technique("t1") {
        TechniqueError::Failed { technique, message } => assert!(technique == "t1" && message.contains("out of memory"), "{message}"),
        other => panic!("a device that fails to open must fail the test, not skip it: {other}"),
    }
}

/// The tests' helper: an unavailable technique is a skip (here, where
/// CLOTHBENCH_REQUIRE_GPU is not set) ...
#[test]
fn an_unavailable_technique_is_a_skip() {
    assert!(!common::require_gpu(), "this test is for machines without CLOTHBENCH_REQUIRE_GPU=1");
    common::unavailable_or_panic("t2", clothbench::technique::TechniqueError::Unavailable { technique: "t2".into(), reason: "no CUDA driver".into() });
}

/// ... and one that is available but fails to build is a failure.
#[test]
#[should_panic(expected = "available but failed to build")]
fn a_technique_that_fails_to_build_fails_the_test() {
    common::unavailable_or_panic("t2", clothbench::technique::TechniqueError::Failed { technique: "t2".into(), message: "NVRTC could not compile".into() });
}

/// The reference reports, records and replays under its registry name (the
/// GPU entries: tests/t1.rs, t2.rs, t3.rs).
#[test]
fn the_reference_reports_records_and_replays_under_its_own_name() {
    common::assert_identity_round_trip(registry::reference().name, "hang");
}

/// The model is built from the scene, the body and the geometry alone:
/// `collision` depends on `model`, never the other way (the view axis
/// belongs to the body).
#[test]
fn the_model_does_not_depend_on_collision_detection() {
    let dir = clothbench::scene::project_root().join("src/model");
    let mut files = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let src = std::fs::read_to_string(&path).unwrap();
        files += 1;
        let uses: Vec<&str> = src.lines().filter(|l| !l.trim_start().starts_with("//") && l.contains("collision::")).collect();
        assert!(uses.is_empty(), "{} uses the collision module: {uses:?}", path.display());
    }
    assert!(files >= 2, "src/model/ holds mod.rs and pieces.rs");
}

/// The CUDA layer's errors say by their type whether a technique is
/// unavailable (no library here: tests skip) or failed (a kernel that does
/// not compile, a driver call that fails: tests fail).
#[test]
fn cuda_errors_make_a_technique_unavailable_only_when_a_library_is_missing() {
    use clothbench::cuda::CudaError;
    assert!(matches!(CudaError::Missing("no CUDA driver library".into()).for_technique("t3"), TechniqueError::Unavailable { .. }));
    let compile = CudaError::Compile { file: "bvh.cu", arch: "compute_90", log: "error: identifier undefined".into() };
    match compile.for_technique("t3") {
        TechniqueError::Failed { technique, message } => assert!(technique == "t3" && message.contains("bvh.cu") && message.contains("undefined"), "{message}"),
        other => panic!("a kernel that does not compile must fail, not skip: {other}"),
    }
    assert!(matches!(CudaError::Invalid("graph capture recorded nothing".into()).for_technique("t2"), TechniqueError::Failed { .. }));
}

/// The guide's Running page names every technique the registry has (the
/// registry is the one list; the guide must not lag it).
#[test]
fn the_guide_names_every_registered_technique() {
    let running = std::fs::read_to_string(clothbench::scene::project_root().join("docs/guide/running.md")).unwrap();
    for t in TECHNIQUES {
        assert!(running.contains(&format!("`{}`", t.name)), "docs/guide/running.md does not name `{}`", t.name);
    }
}
