//! The step plan: the ordered operations one step performs for a scene,
//! written once. The cpu reference executes it, t1 builds its dispatches
//! from it, the CUDA cloth encodes its launches from it and hands it to the
//! block-resident kernel as an op array; each backend's own sequence is
//! tested against it (tests/plan.rs, and the GPU tests).

use super::Model;
use crate::scene::CollisionMethod;

/// What a step reads or writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Vertex positions, m.
    Positions,
    /// Vertex velocities, m/s.
    Velocities,
    /// Which seam pairs have closed.
    SeamClosed,
    /// The body (its pose, maps or BVH).
    Body,
}

impl Quantity {
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Positions => "positions",
            Quantity::Velocities => "velocities",
            Quantity::SeamClosed => "seam_closed",
            Quantity::Body => "body",
        }
    }
}

/// One operation of a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOp {
    /// Spring, damping, gravity and open-seam forces, and the kick of the
    /// velocities (forward Euler also moves x with the old v here: its
    /// writes name positions for that).
    Kick,
    /// Closed seams hold as one: a weld group's members take their mean
    /// velocity, a slide its segment's.
    SeamHold,
    /// Positions move with the new velocities (forward Euler: they moved in
    /// the kick; a device copies them).
    Drift,
    /// Open seams within their tolerance close (a weld group's members, or
    /// a slide onto its segment, joined).
    SeamClose,
    /// Collision detection and response, body and (rays) cloth-cloth.
    Collide,
    /// One colour class of velocity modification, in pass `pass`.
    LimitClass { pass: u32, class: u32 },
    /// A whole Jacobi pass of velocity modification (`simulation.velocity_modification = "jacobi"`).
    LimitJacobi { pass: u32 },
    /// Closed seams rejoined at their one position and velocity (a weld
    /// group's mean, a slide's segment).
    SeamRejoin,
}

impl StepOp {
    pub fn reads(self) -> &'static [Quantity] {
        use Quantity::*;
        match self {
            StepOp::Kick => &[Positions, Velocities, SeamClosed],
            StepOp::SeamHold | StepOp::SeamRejoin => &[Positions, Velocities, SeamClosed],
            StepOp::Drift => &[Positions, Velocities],
            StepOp::SeamClose => &[Positions, Velocities, SeamClosed],
            StepOp::Collide => &[Positions, Velocities, Body],
            StepOp::LimitClass { .. } | StepOp::LimitJacobi { .. } => &[Positions, Velocities],
        }
    }

    pub fn writes(self) -> &'static [Quantity] {
        use Quantity::*;
        match self {
            StepOp::Kick | StepOp::Collide | StepOp::LimitClass { .. } | StepOp::LimitJacobi { .. } | StepOp::SeamRejoin => &[Positions, Velocities],
            StepOp::SeamHold => &[Velocities],
            StepOp::Drift => &[Positions],
            StepOp::SeamClose => &[Positions, Velocities, SeamClosed],
        }
    }

    /// The op's code in kernels/cloth/cloth.cu (OP_*), its class in bits 8 and up.
    pub fn code(self) -> u32 {
        match self {
            StepOp::Kick => 0,
            StepOp::SeamHold => 1,
            StepOp::Drift => 2,
            StepOp::SeamClose => 3,
            StepOp::Collide => 4,
            StepOp::LimitClass { class, .. } => 5 | (class << 8),
            StepOp::SeamRejoin => 6,
            StepOp::LimitJacobi { .. } => 7,
        }
    }

    /// The name of its code in kernels/cloth.cu.
    pub fn code_name(self) -> &'static str {
        match self {
            StepOp::Kick => "OP_KICK",
            StepOp::SeamHold => "OP_SEAM_HOLD",
            StepOp::Drift => "OP_DRIFT",
            StepOp::SeamClose => "OP_SEAM_CLOSE",
            StepOp::Collide => "OP_COLLIDE",
            StepOp::LimitClass { .. } => "OP_LIMIT_CLASS",
            StepOp::SeamRejoin => "OP_SEAM_REJOIN",
            StepOp::LimitJacobi { .. } => "OP_LIMIT_JACOBI",
        }
    }

    /// A short name for listings (`clothbench run SCENE --plan`).
    pub fn describe(self) -> String {
        match self {
            StepOp::Kick => "kick (forces, velocity update)".into(),
            StepOp::SeamHold => "seam hold".into(),
            StepOp::Drift => "drift (x += v dt)".into(),
            StepOp::SeamClose => "seam close".into(),
            StepOp::Collide => "collide (detection, response)".into(),
            StepOp::LimitClass { pass, class } => format!("velocity modification pass {pass} class {class}"),
            StepOp::SeamRejoin => "seam rejoin".into(),
            StepOp::LimitJacobi { pass } => format!("velocity modification pass {pass} (Jacobi, every spring)"),
        }
    }
}

/// The ordered operations of one step of a model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StepPlan {
    pub ops: Vec<StepOp>,
    /// The velocity-modification classes every pass runs, in this order
    /// (the fused tile kernels take them as a range).
    pub limit_classes: std::ops::Range<u32>,
}

impl StepPlan {
    /// How many ops the prediction holds: those before collision (and before
    /// velocity modification where nothing collides), whose positions a
    /// split step hands out as what detection runs on.
    pub fn prediction_len(&self) -> usize {
        self.ops
            .iter()
            .position(|op| matches!(op, StepOp::Collide | StepOp::LimitClass { .. } | StepOp::LimitJacobi { .. } | StepOp::SeamRejoin))
            .unwrap_or(self.ops.len())
    }

    /// The plan as the block-resident kernel reads it (kernels/cloth/cloth.cu's
    /// OP_* codes): per op its kind in the low byte, a class above it.
    pub fn op_codes(&self) -> Vec<u32> {
        self.ops.iter().map(|op| op.code()).collect()
    }
}

impl Model {
    /// Whether a step with `method` collides at all: a body, or the cloth
    /// with itself by rays or by proximity.
    pub fn collides(&self, method: CollisionMethod) -> bool {
        self.body.is_present() || (self.collision.self_collision && method == CollisionMethod::Rays) || self.self_contact()
    }

    /// Whether the cloth's proximity contact is on (`collision.self_contact`).
    pub fn self_contact(&self) -> bool {
        self.collision.self_contact == crate::scene::SelfContact::Proximity
    }

    /// The first velocity-modification class a step runs: class 0 holds the
    /// tethers, empty without pins.
    pub fn first_limit_class(&self) -> usize {
        if self.limit_colour_offsets[1] > 0 {
            0
        } else {
            1
        }
    }

    /// The step plan for collision by `method`.
    pub fn step_plan(&self, method: CollisionMethod) -> StepPlan {
        let seams = !self.seams.is_empty();
        let mut ops = vec![StepOp::Kick];
        if seams {
            ops.push(StepOp::SeamHold);
        }
        ops.push(StepOp::Drift);
        if seams {
            ops.push(StepOp::SeamClose);
        }
        if self.collides(method) {
            ops.push(StepOp::Collide);
        }
        let passes = self.sim.velocity_passes;
        let limit_classes = self.first_limit_class() as u32..self.limit_classes() as u32;
        let jacobi = self.sim.velocity_modification.is_jacobi();
        for pass in 0..passes {
            if jacobi {
                ops.push(StepOp::LimitJacobi { pass });
            }
            for class in limit_classes.clone().filter(|_| !jacobi) {
                ops.push(StepOp::LimitClass { pass, class });
            }
            // A sewn pair is one point: each pass ends by rejoining it.
            if seams {
                ops.push(StepOp::SeamRejoin);
            }
        }
        if seams && passes == 0 {
            ops.push(StepOp::SeamRejoin);
        }
        StepPlan { ops, limit_classes }
    }
}
