//! Technique 3 (`t3`): the cloth in CUDA (the shared CUDA cloth pipeline of
//! t2, src/backends/cuda/cloth.rs), collision by ray casting over linear BVHs built
//! and refit on the device (src/backends/cuda/bvh.rs, kernels/bvh/bvh.cu), cloth-body and
//! cloth-cloth. The per-vertex detection is kernels/bvh/rays.cuh, the f32 mirror
//! of the cpu reference's src/collision/rays.rs, checked against it on the
//! CPU (tests/ray_contacts.rs).
//!
//! BVHs: the body's is built once (from its first pose) and refit when it
//! moves; the cloth's is built once from the rest positions (its topology
//! never changes), refit every step, and rebuilt by the rule of
//! [`REBUILD_RATIO`].

use crate::collision::{Contact, Contacts, RayHitCounts, RayKind, RayRecord};
use crate::cuda::bvh::{Box3, BvhKernels, DeviceBvh, RayBuffers, RayCounts, RayParams};
use crate::cuda::cloth::{open_device, vec3s, ClothView, CudaCloth, DeviceCollision, F32s, StageEvents, U32s};
use crate::cuda::{CudaError, StepParams};
use crate::model::{Model, State};
use crate::scene::{CollisionMethod, RayLengthMode};
use crate::technique::{Control, PlannedStage, Stage, TechniqueError};
use cudarc::driver::CudaStream;
use glam::DVec3;
use std::sync::Arc;

mod proximity;
pub use proximity::{launch_plan as proximity_launch_plan, triangle_sides, PAIR_WORDS, SWEEPS as PROXIMITY_SWEEPS};

/// The rebuild rule of the cloth's BVH: every [`CHECK_EVERY`] steps the sum
/// of its internal nodes' surface areas is measured; when it exceeds the
/// value measured first after the last build by this factor, the tree is
/// rebuilt (Morton codes of the current triangles, new hierarchy). A refit
/// keeps a tree valid whatever the motion; only its boxes grow looser.
/// Measured with the device's build on the CPU (tests/ray_contacts.rs): a
/// folding cloth shrinks the sum and its refit tree stays within 0.88-1.04x
/// of a fresh build's (no rebuild is due), while motions that tear
/// neighbours apart (half the sheet moved 1 m: 3.3x the sum, 1.34x a fresh
/// build's) trip it.
pub const REBUILD_RATIO: f64 = 1.5;
pub const CHECK_EVERY: u64 = 64;

/// Bodies with more closed parts than the inside test counts (kernels/bvh/rays.cuh's RAY_PARTS).
const MAX_PARTS: usize = 16;

/// t3: the CUDA cloth with ray-cast collision.
pub type RayTechnique = CudaCloth<RayCollision>;

/// t3 made as the registry entry `name`, the name it reports, records and fails under.
pub fn new(name: &'static str, model: &Model, collision: CollisionMethod) -> Result<RayTechnique, TechniqueError> {
    let unavailable = |reason: String| TechniqueError::Unavailable { technique: name.into(), reason };
    if collision != CollisionMethod::Rays && (model.body.is_present() || model.collision.self_collision) {
        return Err(unavailable(format!("t3 detects collisions by rays only; use --collision rays (got {})", collision.name())));
    }
    let (stream, device_name) = open_device(name)?;
    let collides = model.body.is_present() || model.collision.self_collision || model.self_contact();
    let rays = if collides { Some(RayCollision::new(name, &stream, model)?) } else { None };
    CudaCloth::new(name, stream, device_name, model, rays)
}

/// The body on the device: its mesh, BVH, face normals and vertex velocities.
struct DeviceBody {
    positions: F32s,
    triangles: U32s,
    normals: F32s,
    velocity: F32s,
    part_starts: U32s,
    bvh: DeviceBvh,
    /// The pose changed since the last refit: refit at the next step.
    moved: bool,
    /// A moving human: skinned on the device from its joints.
    skin: Option<DeviceSkin>,
    /// When a moving body's refit tree is rebuilt.
    rule: RebuildRule,
}

/// A skinned body's rest mesh, weights and this step's joints on the device.
struct DeviceSkin {
    rest: F32s,
    influences: U32s,
    joints: F32s,
    /// Joints uploaded for the next step: skin before the refit.
    pending: bool,
}

/// The rebuild rule's state of a refit BVH (the cloth's; a moving body's).
#[derive(Default)]
struct RebuildRule {
    /// Internal-node area measured first after the last build, m².
    reference_area: Option<f64>,
    last_ratio: f64,
    last_check: u64,
    rebuild_pending: bool,
    rebuilds: u32,
}

impl RebuildRule {
    /// Measures the tree every CHECK_EVERY steps and marks a rebuild due
    /// once its area passes REBUILD_RATIO times the first measure.
    fn check(&mut self, bvh: &mut DeviceBvh, k: &BvhKernels, s: &Arc<CudaStream>, step: u64) -> Result<(), CudaError> {
        if self.rebuild_pending || (self.reference_area.is_some() && step < self.last_check + CHECK_EVERY) {
            return Ok(());
        }
        let area = bvh.internal_area(k, s)?;
        self.last_check = step;
        match self.reference_area {
            None => self.reference_area = Some(area),
            Some(a0) => {
                self.last_ratio = if a0 > 0.0 { area / a0 } else { 1.0 };
                self.rebuild_pending = self.last_ratio > REBUILD_RATIO;
            }
        }
        Ok(())
    }

    /// Whether a rebuild is due now (then the next measure starts afresh).
    fn take_rebuild(&mut self) -> bool {
        let due = std::mem::take(&mut self.rebuild_pending);
        if due {
            self.reference_area = None;
            self.rebuilds += 1;
        }
        due
    }
}

/// The cloth's BVH and its rebuild rule.
struct ClothBvh {
    bvh: DeviceBvh,
    rule: RebuildRule,
}

pub struct RayCollision {
    kernels: BvhKernels,
    params: RayParams,
    static_body: bool,
    body: Option<DeviceBody>,
    cloth: Option<ClothBvh>,
    cloth_triangles: U32s,
    /// Model::weld_root per vertex, for the cloth rays' skip of a sewn group's triangles.
    cloth_weld_root: U32s,
    /// A one-float stand-in for absent buffers (no body, no self-collision).
    none_f32: F32s,
    none_u32: U32s,
    /// Where the kernel is told to log rays while it logs none.
    no_rays: F32s,
    buffer: F32s,
    target: F32s,
    surface: F32s,
    /// 4 Vec4s per vertex, allocated the first time rays are recorded.
    rays: Option<F32s>,
    counters: U32s,
    pre: F32s,
    /// The cloth-cloth proximity contact (`collision.self_contact`), if on.
    proximity: Option<proximity::DeviceProximity>,
}

fn f32s3(v: &[DVec3]) -> Vec<f32> {
    v.iter().flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect()
}

impl DeviceBody {
    /// The body at t = 0 on the device, its BVH built and its face normals
    /// made (a moving human also its rest mesh and rig, skinned there each
    /// step); with how many part starts the inside test reads.
    fn upload(name: &'static str, stream: &Arc<CudaStream>, kernels: &BvhKernels, model: &Model) -> Result<(Self, u32), TechniqueError> {
        let failed = |e: CudaError| e.for_technique(name);
        let up = |e: cudarc::driver::DriverError| failed(CudaError::Driver { what: "device memory".into(), error: e });
        let pose = model.body.at(0.0);
        let mesh = &pose.mesh;
        if mesh.part_starts.len() + 1 > MAX_PARTS {
            return Err(TechniqueError::Unavailable {
                technique: name.into(),
                reason: format!("the body has {} closed parts; t3's inside test counts at most {MAX_PARTS}", mesh.part_starts.len() + 1),
            });
        }
        let pos = f32s3(&mesh.positions);
        let positions = stream.clone_htod(&pos).map_err(up)?;
        let triangles = stream.clone_htod(&flat_triangles(&mesh.triangles)).map_err(up)?;
        let count = mesh.triangles.len() as u32;
        let mut bvh = DeviceBvh::alloc(stream, count).map_err(failed)?;
        bvh.build(kernels, stream, &positions, 3, &triangles, Box3::of(&pos, 3)).map_err(failed)?;
        let mut normals = stream.alloc_zeros::<f32>(3 * count as usize).map_err(up)?;
        kernels.face_normals(stream, count, &positions, &triangles, &mut normals).map_err(failed)?;
        let starts = if mesh.part_starts.is_empty() { vec![0u32] } else { mesh.part_starts.clone() };
        let skin = match &model.body.human {
            Some(h) if !model.body.is_static() && !pose.joint_transforms.is_empty() => Some(DeviceSkin {
                rest: stream.clone_htod(&f32s3(&h.rest.positions)).map_err(up)?,
                influences: stream.clone_htod(&h.rig.gpu_influences()).map_err(up)?,
                joints: stream.alloc_zeros::<f32>(12 * h.rig.joints.len()).map_err(up)?,
                pending: false,
            }),
            _ => None,
        };
        let body = DeviceBody {
            skin,
            rule: RebuildRule { last_ratio: 1.0, ..Default::default() },
            velocity: stream.alloc_zeros::<f32>(pos.len()).map_err(up)?,
            part_starts: stream.clone_htod(&starts).map_err(up)?,
            positions,
            triangles,
            normals,
            bvh,
            moved: false,
        };
        Ok((body, mesh.part_starts.len() as u32))
    }
}

fn flat_triangles(t: &[[u32; 3]]) -> Vec<u32> {
    t.iter().flatten().copied().collect()
}

impl RayCollision {
    fn new(name: &'static str, stream: &Arc<CudaStream>, model: &Model) -> Result<Self, TechniqueError> {
        let failed = |e: CudaError| e.for_technique(name);
        let up = |e: cudarc::driver::DriverError| failed(CudaError::Driver { what: "device memory".into(), error: e });
        let kernels = BvhKernels::load(stream.context()).map_err(failed)?;
        let n = model.vertex_count();
        let cloth_triangles = stream.clone_htod(&flat_triangles(&model.triangles)).map_err(up)?;
        let roots: Vec<u32> = (0..n as u32).map(|v| model.weld_root(v)).collect();
        let cloth_weld_root = stream.clone_htod(&roots).map_err(up)?;
        let (body, part_start_count) =
            if model.body.is_present() { DeviceBody::upload(name, stream, &kernels, model).map(|(b, parts)| (Some(b), parts))? } else { (None, 0) };
        let mut cloth = None;
        if model.collision.self_collision && !model.triangles.is_empty() {
            // Built once on the rest positions (the topology never changes); refit every step.
            let rest = f32s3(&model.rest_positions);
            let positions = stream.clone_htod(&rest).map_err(up)?;
            let mut bvh = DeviceBvh::alloc(stream, model.triangles.len() as u32).map_err(failed)?;
            bvh.build(&kernels, stream, &positions, 3, &cloth_triangles, Box3::of(&rest, 3)).map_err(failed)?;
            cloth = Some(ClothBvh { bvh, rule: RebuildRule { last_ratio: 1.0, ..Default::default() } });
        }
        let proximity = match model.self_contact() && !model.triangles.is_empty() {
            true => Some(proximity::DeviceProximity::new(stream, &kernels, model).map_err(failed)?),
            false => None,
        };
        let col = &model.collision;
        let params = RayParams {
            ray_length: col.ray_length as f32,
            swept: (col.ray_mode == RayLengthMode::Swept) as u32,
            has_body: body.is_some() as u32,
            has_body_velocity: 0,
            self_collision: cloth.is_some() as u32,
            record_rays: 0,
            part_start_count,
        };
        Ok(Self {
            params,
            static_body: model.body.is_static(),
            body,
            cloth,
            cloth_triangles,
            cloth_weld_root,
            none_f32: stream.alloc_zeros::<f32>(NONE_LEN).map_err(up)?,
            none_u32: stream.alloc_zeros::<u32>(NONE_LEN).map_err(up)?,
            no_rays: stream.alloc_zeros::<f32>(NONE_LEN).map_err(up)?,
            buffer: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            target: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            surface: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            rays: None,
            counters: stream.alloc_zeros::<u32>(RayCounts::LEN).map_err(up)?,
            pre: stream.alloc_zeros::<f32>(4 * n).map_err(up)?,
            proximity,
            kernels,
        })
    }
}

/// Length of the stand-ins for absent buffers: a BvhNode's floats, so even a
/// read of the root of an absent tree (never made) stays inside.
const NONE_LEN: usize = crate::cuda::bvh::NODE_FLOATS;

impl DeviceCollision for RayCollision {
    fn method(&self) -> CollisionMethod {
        CollisionMethod::Rays
    }

    fn describe(&self) -> String {
        let mode = if self.params.swept == 1 { "swept" } else { "fixed" };
        format!("rays ({mode} length {} mm) over linear BVHs (Karras, bitonic sort, refit)", self.params.ray_length * 1e3)
    }

    fn report(&self) -> Option<String> {
        let rule = |what: &str, r: &RebuildRule| {
            format!(
                "{what} BVH refit every step, rebuilt {} times (rule: internal-node area past {REBUILD_RATIO}x its value after the last build, checked every {CHECK_EVERY} steps; last ratio {:.3})",
                r.rebuilds, r.last_ratio
            )
        };
        let mut parts = Vec::new();
        if let Some(b) = self.body.as_ref().filter(|_| !self.static_body) {
            parts.push(rule("body", &b.rule));
        }
        if let Some(c) = &self.cloth {
            parts.push(rule("cloth", &c.rule));
        }
        (!parts.is_empty()).then(|| parts.join("; "))
    }

    fn planned(&self) -> Vec<PlannedStage> {
        let mut s = Vec::new();
        if self.body.is_some() {
            let skinned = self.body.as_ref().is_some_and(|b| b.skin.is_some());
            s.push(PlannedStage::with(
                Stage::BodyBvh,
                if self.static_body {
                    "built once"
                } else if skinned {
                    "skinned on the device, refit every step, rebuilt when refit quality falls"
                } else {
                    "refit every step, rebuilt when refit quality falls"
                },
            ));
        }
        if self.cloth.is_some() {
            s.push(PlannedStage::with(Stage::ClothBvh, "refit every step"));
        }
        s.push(PlannedStage::new(Stage::Normals));
        s.push(PlannedStage::with(Stage::Collision, "rays"));
        s.push(PlannedStage::new(Stage::Response));
        if self.proximity.is_some() {
            s.push(PlannedStage::with(
                Stage::SelfContact,
                "proximity pairs from a swept BVH, untangling of the crossings it starts with, repulsion and continuous test (Jacobi)",
            ));
        }
        s
    }

    fn computes_normals(&self) -> bool {
        true
    }

    fn wants_step_start(&self) -> bool {
        self.proximity.is_some()
    }

    fn needs_host_step(&self) -> bool {
        !self.static_body || self.cloth.as_ref().is_some_and(|c| c.rule.rebuild_pending)
    }

    fn before_steps(&mut self, s: &Arc<CudaStream>, step: u64) -> Result<(), CudaError> {
        if let Some(b) = self.body.as_mut().filter(|_| !self.static_body) {
            b.rule.check(&mut b.bvh, &self.kernels, s, step)?;
        }
        if let Some(c) = &mut self.cloth {
            c.rule.check(&mut c.bvh, &self.kernels, s, step)?;
        }
        Ok(())
    }

    fn before_step(&mut self, s: &Arc<CudaStream>, _model: &Model, control: &Control, _step: u64) -> Result<Vec<(Stage, f64)>, CudaError> {
        self.params.has_body_velocity = 0;
        let Some(b) = &mut self.body else { return Ok(Vec::new()) };
        let t0 = std::time::Instant::now();
        let up = |e: cudarc::driver::DriverError| CudaError::Driver { what: "body upload".into(), error: e };
        if control.body_moved {
            if let Some(pose) = control.body.as_ref() {
                match (&mut b.skin, pose.whole()) {
                    // Only the joints cross the bus; positions and velocities are made on the device.
                    (Some(skin), _) if !pose.joint_transforms().is_empty() => {
                        s.memcpy_htod(&crate::body::skin::gpu_joint_matrices(pose.joint_transforms()), &mut skin.joints).map_err(up)?;
                        skin.pending = true;
                        self.params.has_body_velocity = 1;
                    }
                    (_, Some(whole)) => s.memcpy_htod(&f32s3(&whole.mesh.positions), &mut b.positions).map_err(up)?,
                    (_, None) => return Err(CudaError::Invalid("a rig-only body pose for a body t3 does not skin".into())),
                }
                b.moved = true;
            }
        }
        if let Some(v) = control.body_velocity.as_deref().filter(|_| !b.skin.as_ref().is_some_and(|k| k.pending)) {
            s.memcpy_htod(&f32s3(v), &mut b.velocity).map_err(up)?;
            self.params.has_body_velocity = 1;
        }
        // The pose's upload is host work of the body's BVH stage (its refit runs on the device).
        Ok(if b.moved { vec![(Stage::BodyBvh, t0.elapsed().as_secs_f64())] } else { Vec::new() })
    }

    fn encode(&mut self, s: &Arc<CudaStream>, p: &StepParams, mut cloth: ClothView<'_>, events: &mut StageEvents, record_rays: bool) -> Result<(), CudaError> {
        let k = &self.kernels;
        if let Some(b) = &mut self.body {
            if std::mem::take(&mut b.moved) {
                let a = events.start(s)?;
                let vertices = (b.positions.len() / 3) as u32;
                if let Some(skin) = b.skin.as_mut().filter(|k| k.pending) {
                    skin.pending = false;
                    k.skin_body(s, vertices, &skin.rest, &skin.influences, &skin.joints, 1.0 / p.dt, &mut b.positions, &mut b.velocity)?;
                }
                if b.rule.take_rebuild() {
                    let scene = b.bvh.root_box(s)?;
                    b.bvh.build(k, s, &b.positions, 3, &b.triangles, scene)?;
                } else {
                    b.bvh.refit(k, s, &b.positions, 3, &b.triangles)?;
                }
                k.face_normals(s, b.bvh.n, &b.positions, &b.triangles, &mut b.normals)?;
                events.end(s, Stage::BodyBvh, a)?;
            }
        }
        if let Some(c) = &mut self.cloth {
            let a = events.start(s)?;
            if c.rule.take_rebuild() {
                // Never inside a graph: a pending rebuild takes its step alone.
                let scene = c.bvh.root_box(s)?;
                c.bvh.build(k, s, cloth.x, 4, &self.cloth_triangles, scene)?;
            } else {
                c.bvh.refit(k, s, cloth.x, 4, &self.cloth_triangles)?;
            }
            events.end(s, Stage::ClothBvh, a)?;
        }
        let a = events.start(s)?;
        cloth.compute_normals(s, p)?;
        events.end(s, Stage::Normals, a)?;
        let a = events.start(s)?;
        self.params.record_rays = record_rays as u32;
        if record_rays && self.rays.is_none() {
            self.rays = Some(s.alloc_zeros::<f32>(16 * p.n as usize).map_err(CudaError::driver("ray log memory"))?);
        }
        s.memset_zeros(&mut self.counters).map_err(CudaError::driver("the ray counters"))?;
        let none = &self.none_f32;
        let body = self.body.as_ref();
        let buffers = RayBuffers {
            x: cloth.x,
            v: cloth.v,
            normals: cloth.normals,
            body_nodes: body.map_or(none, |b| &b.bvh.nodes),
            body_positions: body.map_or(none, |b| &b.positions),
            body_triangles: body.map_or(&self.none_u32, |b| &b.triangles),
            body_normals: body.map_or(none, |b| &b.normals),
            body_velocity: body.map_or(none, |b| &b.velocity),
            part_starts: body.map_or(&self.none_u32, |b| &b.part_starts),
            cloth_nodes: self.cloth.as_ref().map_or(none, |c| &c.bvh.nodes),
            cloth_triangles: &self.cloth_triangles,
            cloth_weld_root: &self.cloth_weld_root,
            buffer: &mut self.buffer,
            target: &mut self.target,
            surface: &mut self.surface,
            rays: if record_rays { self.rays.as_mut().unwrap_or(&mut self.no_rays) } else { &mut self.no_rays },
            counters: &mut self.counters,
            pre: &mut self.pre,
        };
        k.ray_contacts(s, p, &self.params, buffers)?;
        events.end(s, Stage::Collision, a)?;
        let a = events.start(s)?;
        k.ray_response(s, p, cloth.x, cloth.v, &self.buffer, &self.target, &self.surface)?;
        events.end(s, Stage::Response, a)?;
        if let Some(prox) = &mut self.proximity {
            let a = events.start(s)?;
            prox.encode(k, s, p, cloth.x_start, cloth.x, cloth.v, &self.cloth_weld_root)?;
            events.end(s, Stage::SelfContact, a)?;
        }
        Ok(())
    }

    fn download(&mut self, s: &Arc<CudaStream>, model: &Model, _state: &State, contacts: &mut Contacts, _made: &[(Stage, f64)]) -> Result<(), CudaError> {
        let get = |b: &F32s| s.clone_dtoh(b).map_err(CudaError::driver("the collision buffers"));
        let pre = vec3s(&get(&self.pre)?);
        let buffer = get(&self.buffer)?;
        let target = get(&self.target)?;
        let surface = get(&self.surface)?;
        let c = RayCounts::from_slice(&s.clone_dtoh(&self.counters).map_err(CudaError::driver("the ray counters"))?);
        contacts.ray_hits = Some(RayHitCounts { body: c.body as usize, cloth: c.cloth as usize, second_ray: c.second_ray as usize, inside: c.inside as usize });
        if c.overflowed > 0 {
            return Err(CudaError::Invalid(format!("{} vertices' ray queries overflowed their fixed stacks or crossing lists", c.overflowed)));
        }
        let n = model.vertex_count();
        contacts.buffer = buffer.chunks_exact(4).map(|q| [q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64]).collect();
        for i in 0..n {
            let kind = target[4 * i + 3] as i32;
            if kind == 0 {
                continue;
            }
            let q = |a: &[f32]| DVec3::new(a[4 * i] as f64, a[4 * i + 1] as f64, a[4 * i + 2] as f64);
            let c = Some(Contact { normal: q(&buffer), target: q(&target), surface_velocity: q(&surface) });
            if kind == 1 {
                contacts.body[i] = c;
            } else {
                contacts.cloth[i] = c;
            }
        }
        // The last step's parameters: whether it logged its rays.
        if self.params.record_rays == 1 {
            if let Some(r) = &self.rays {
                let r = get(r)?;
                for (i, o) in pre.iter().enumerate() {
                    for (ray, kind) in [RayKind::Velocity, RayKind::AntiNormal].into_iter().enumerate() {
                        let e = 16 * i + 8 * ray;
                        let d = DVec3::new(r[e] as f64, r[e + 1] as f64, r[e + 2] as f64);
                        if d == DVec3::ZERO {
                            continue;
                        }
                        let hit = r[e + 4];
                        contacts.rays.push(RayRecord {
                            vertex: i as u32,
                            kind,
                            origin: *o,
                            direction: d,
                            length: r[e + 3] as f64,
                            hit: (hit >= 0.0).then_some(hit as f64),
                        });
                    }
                }
            }
        }
        contacts.positions = pre;
        if let Some(prox) = &self.proximity {
            contacts.self_contact = Some(prox.counts(s)?);
        }
        Ok(())
    }
}
