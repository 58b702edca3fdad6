//! The second pass of loading: every range, file and cross-reference of a
//! parsed scene checked, each error located in the source text.

use super::locate::{Key, Locator};
use super::*;
use std::path::Path;

pub(super) fn finite3(v: [f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Scene {
    pub(super) fn validate(&self, loc: &Locator, base: &Path) -> Result<(), SceneError> {
        self.validate_simulation(loc)?;
        self.validate_collision(loc)?;
        let corners = self.validate_cloths(loc, base)?;
        self.validate_seams(loc, &corners)?;
        self.validate_body(loc, base)?;
        let c = &self.collision;
        if c.self_collision && c.method != CollisionMethod::Rays {
            return Err(loc.error(&[Key::Name("collision"), Key::Name("self_collision")], "expected self_collision only with method = \"rays\""));
        }
        Ok(())
    }

    /// The description and `[simulation]`.
    fn validate_simulation(&self, loc: &Locator) -> Result<(), SceneError> {
        use Key::Name as N;
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let nonneg = |path: &[Key], v: f64, what: &str| non_negative(loc, path, v, what);
        let vec3 = |path: &[Key], v: [f64; 3]| finite_vec3(loc, path, v);
        let sim = &self.simulation;
        let s = N("simulation");
        if self.description.trim().is_empty() || self.description.contains('\n') {
            return Err(loc.error(&[N("description")], "expected a non-empty one-line description"));
        }
        limits::dt(sim.dt).map_err(|m| loc.error(&[s, N("dt")], m))?;
        limits::steps(sim.steps).map_err(|m| loc.error(&[s, N("steps")], m))?;
        vec3(&[s, N("gravity")], sim.gravity)?;
        nonneg(&[s, N("gravity_from")], sim.gravity_from, "a time in seconds")?;
        nonneg(&[s, N("sewing_damping")], sim.sewing_damping, "a damping rate in 1/s")?;
        pos(&[s, N("sewing_speed")], sim.sewing_speed, "a closing speed in m/s")?;
        pos(&[s, N("hold_until")], sim.hold_until, "a time in s")?;
        pos(&[s, N("hold_rate")], sim.hold_rate, "an angular frequency in 1/s")?;
        nonneg(&[s, N("tau")], sim.tau, "the super-elasticity threshold tau")?;
        pos(&[s, N("blowup_speed")], sim.blowup_speed, "a blow-up speed in m/s")?;
        limits::velocity_passes(sim.velocity_passes).map_err(|m| loc.error(&[s, N("velocity_passes")], m))?;
        Ok(())
    }

    /// `[collision]`.
    fn validate_collision(&self, loc: &Locator) -> Result<(), SceneError> {
        use Key::Name as N;
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let nonneg = |path: &[Key], v: f64, what: &str| non_negative(loc, path, v, what);
        let c = N("collision");
        let col = &self.collision;
        if !(col.friction_coefficient.is_finite() && (0.0..=10.0).contains(&col.friction_coefficient)) {
            return Err(loc.error(&[c, N("friction_coefficient")], format!("expected a Coulomb coefficient in [0, 10], got {}", col.friction_coefficient)));
        }
        if !(col.resilience.is_finite() && (0.0..=1.0).contains(&col.resilience)) {
            return Err(loc.error(&[c, N("resilience")], format!("expected a coefficient in [0, 1], got {}", col.resilience)));
        }
        nonneg(&[c, N("offset")], col.offset, "an offset in metres")?;
        pos(&[c, N("ray_length")], col.ray_length, "a ray length in metres")?;
        limits::map_resolution(col.map_resolution).map_err(|m| loc.error(&[c, N("map_resolution")], m))?;
        if !(col.self_thickness.is_finite() && col.self_thickness > 0.0 && col.self_thickness <= 0.1) {
            return Err(loc.error(&[c, N("self_thickness")], format!("expected a thickness in metres in (0, 0.1], got {}", col.self_thickness)));
        }
        Ok(())
    }

    /// Every `[[cloth]]` piece; for each, its outline's corner count where
    /// it is a pattern piece (the outline read once, here, for the seams' checks too).
    fn validate_cloths(&self, loc: &Locator, base: &Path) -> Result<Vec<Option<usize>>, SceneError> {
        use Key::{Index as I, Name as N};
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let nonneg = |path: &[Key], v: f64, what: &str| non_negative(loc, path, v, what);
        let vec3 = |path: &[Key], v: [f64; 3]| finite_vec3(loc, path, v);
        let mut corners = Vec::with_capacity(self.cloths.len());
        if self.cloths.is_empty() {
            return Err(loc.error(&[N("cloth")], "expected at least one [[cloth]] piece"));
        }
        for (ci, cl) in self.cloths.iter().enumerate() {
            let p = |k: &'static str| [N("cloth"), I(ci), N(k)];
            if let Some(pat) = &cl.pattern {
                corners.push(Some(self.validate_pattern(loc, base, ci, cl, pat)?));
            } else {
                corners.push(None);
                if cl.wrap.is_some() {
                    return Err(loc.error(&p("wrap"), "expected wrap only on a pattern piece ([cloth.pattern])"));
                }
                if cl.grid[0] < 2 || cl.grid[1] < 2 {
                    return Err(loc.error(&p("grid"), format!("expected a grid of at least 2x2 vertices, got {}x{}", cl.grid[0], cl.grid[1])));
                }
                if (cl.grid[0] as u64) * (cl.grid[1] as u64) > 16_777_216 {
                    return Err(loc.error(&p("grid"), "expected at most 2^24 vertices per piece"));
                }
                pos(&p("spacing"), cl.spacing, "a spacing in metres")?;
                pos(&p("mass"), cl.mass, "a mass in kg")?;
            }
            if !cl.is_pattern() && !(cl.stretch > 0.0) {
                return Err(loc.error(&p("stretch"), format!("expected a stretch stiffness in N/m > 0, got {}", cl.stretch)));
            }
            for key in ["stretch", "shear", "bend"] {
                let v = match key {
                    "stretch" => cl.stretch,
                    "shear" => cl.shear,
                    _ => cl.bend,
                };
                nonneg(&p(key), v, "a stiffness in N/m")?;
            }
            nonneg(&p("damping"), cl.damping, "a damping coefficient in N*s/m")?;
            vec3(&p("origin"), cl.origin)?;
            for key in ["u_axis", "v_axis"] {
                let a = if key == "u_axis" { cl.u_axis } else { cl.v_axis };
                let len = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                if !(len.is_finite() && len > 1e-9) {
                    return Err(loc.error(&p(key), format!("expected a non-zero finite direction, got {a:?}")));
                }
            }
            let (u, v) = (glam::DVec3::from(cl.u_axis).normalize(), glam::DVec3::from(cl.v_axis).normalize());
            if u.cross(v).length() < 1e-6 {
                return Err(loc.error(&p("v_axis"), "expected v_axis not parallel to u_axis"));
            }
            for (pi, pin) in cl.pins.iter().enumerate() {
                if pin[0] >= cl.grid[0] || pin[1] >= cl.grid[1] {
                    return Err(loc.error(
                        &[N("cloth"), I(ci), N("pins"), I(pi)],
                        format!("expected a pin inside the {}x{} grid, got {:?}", cl.grid[0], cl.grid[1], pin),
                    ));
                }
            }
            if self.cloths[..ci].iter().any(|o| !cl.name.is_empty() && o.name == cl.name) {
                return Err(loc.error(&p("name"), format!("expected unique cloth names, `{}` is used twice", cl.name)));
            }
        }
        Ok(corners)
    }

    /// Every `[[seam]]`: its sides name pieces, and edges or corners of them
    /// (`corners`: each pattern piece's outline corner count).
    fn validate_seams(&self, loc: &Locator, corners: &[Option<usize>]) -> Result<(), SceneError> {
        use Key::{Index as I, Name as N};
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        for (si, seam) in self.seams.iter().enumerate() {
            let mut lens = [None::<u32>; 2];
            for (k, side) in [("a", &seam.a), ("b", &seam.b)] {
                let f = |name: &'static str| [N("seam"), I(si), N(k), N(name)];
                let Some((ci, cl)) = self.cloths.iter().enumerate().find(|(_, c)| c.name == side.cloth) else {
                    return Err(loc.error(&f("cloth"), format!("expected the name of a [[cloth]] piece, got `{}`", side.cloth)));
                };
                match (&cl.pattern, &side.edge, side.corners) {
                    (None, Some(e), None) => {
                        let Some(edge) = Edge::parse(e) else {
                            return Err(loc.error(&f("edge"), format!("expected a grid edge (i0, i_max, j0 or j_max) of `{}`, got `{e}`", cl.name)));
                        };
                        lens[(k == "b") as usize] = Some(match edge {
                            Edge::I0 | Edge::IMax => cl.grid[1],
                            Edge::J0 | Edge::JMax => cl.grid[0],
                        });
                    }
                    (None, _, _) => return Err(loc.error(&f("edge"), format!("expected `edge` = i0, i_max, j0 or j_max of grid piece `{}`", cl.name))),
                    (Some(pat), Some(e), None) => {
                        if !pat.edges.contains_key(e) {
                            let names: Vec<&str> = pat.edges.keys().map(String::as_str).collect();
                            return Err(
                                loc.error(&f("edge"), format!("expected one of the edges of pattern piece `{}` ({}), got `{e}`", cl.name, names.join(", ")))
                            );
                        }
                    }
                    (Some(_), None, Some(run)) => {
                        let corners = corners[ci].unwrap_or(0);
                        if run.iter().any(|&c| c >= corners) || run[0] == run[1] {
                            return Err(
                                loc.error(&f("corners"), format!("expected two different corners of `{}`'s {corners} (0..{corners}), got {run:?}", cl.name))
                            );
                        }
                    }
                    (Some(_), _, _) => {
                        return Err(loc.error(&[N("seam"), I(si), N(k)], format!("expected either `edge` (a name) or `corners` of pattern piece `{}`", cl.name)))
                    }
                }
            }
            if let [Some(a), Some(b)] = lens {
                if a != b && seam.match_vertices {
                    return Err(loc.error(&[N("seam"), I(si)], format!("expected edges of equal vertex count, got {a} and {b} (or match_vertices = false)")));
                }
            }
            if let Some(k) = seam.stiffness {
                pos(&[N("seam"), I(si), N("stiffness")], k, "a seam stiffness in N/m")?;
            }
            pos(&[N("seam"), I(si), N("tolerance")], seam.tolerance, "a seam tolerance in metres")?;
            if let Some(t) = seam.junction_tolerance {
                pos(&[N("seam"), I(si), N("junction_tolerance")], t, "a junction tolerance in metres")?;
            }
        }

        Ok(())
    }

    /// `[body]` and its keyframes.
    fn validate_body(&self, loc: &Locator, base: &Path) -> Result<(), SceneError> {
        use Key::Name as N;
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let vec3 = |path: &[Key], v: [f64; 3]| finite_vec3(loc, path, v);
        let b = N("body");
        let body = &self.body;
        vec3(&[b, N("center")], body.center)?;
        vec3(&[b, N("axis")], body.axis)?;
        vec3(&[b, N("translate")], body.translate)?;
        vec3(&[b, N("rotate")], body.rotate)?;
        match body.kind {
            BodyKind::Sphere | BodyKind::Capsule => pos(&[b, N("radius")], body.radius, "a radius in metres")?,
            BodyKind::Plane => {
                pos(&[b, N("size")], body.size, "a slab size in metres")?;
                if glam::DVec3::from(body.axis).length() < 1e-9 {
                    return Err(loc.error(&[b, N("axis")], "expected a non-zero plane normal"));
                }
            }
            BodyKind::Mannequin => pos(&[b, N("height")], body.height, "a height in metres")?,
            BodyKind::Obj => {
                pos(&[b, N("scale")], body.scale, "a scale")?;
                let Some(p) = &body.path else {
                    return Err(loc.error(&[b, N("path")], "expected the path of an OBJ file for kind = \"obj\""));
                };
                let full = base.join(p);
                if !full.is_file() {
                    return Err(loc.error(&[b, N("path")], format!("OBJ file {} does not exist", full.display())));
                }
            }
            BodyKind::Garmentcode => {
                garmentcode_bodies::find(body.garmentcode_name()).map_err(|e| loc.error(&[b, N("name")], e))?;
                if body.path.is_some() || body.scale != 1.0 {
                    return Err(
                        loc.error(&[b, N("path")], "expected no path or scale for kind = \"garmentcode\" (its bodies ship in bodies/garmentcode, in metres)")
                    );
                }
            }
            BodyKind::Human => self.validate_human(loc, base)?,
            BodyKind::None => {}
        }
        if body.name.is_some() && body.kind != BodyKind::Garmentcode {
            return Err(loc.error(&[b, N("name")], "expected kind = \"garmentcode\" for a body's name"));
        }
        if body.kind != BodyKind::Human && (body.motion.is_some() || !body.joint_angles.is_empty() || body.named_pose != "rest") {
            return Err(loc.error(&[b, N("kind")], "expected kind = \"human\" for named_pose, joint_angles or motion"));
        }
        if body.kind == BodyKind::Capsule && glam::DVec3::from(body.axis).length() < 1e-9 {
            return Err(loc.error(&[b, N("axis")], "expected a non-zero capsule axis"));
        }
        self.validate_keyframes(loc)
    }

    /// A human `[body]`: its directory, joint angles and motion.
    fn validate_human(&self, loc: &Locator, base: &Path) -> Result<(), SceneError> {
        use Key::Name as N;
        let pos = |path: &[Key], v: f64, what: &str| positive(loc, path, v, what);
        let b = N("body");
        let body = &self.body;
        pos(&[b, N("height")], body.height, "a height in metres")?;
        if let Some(p) = &body.path {
            let full = base.join(p);
            if !full.join("body.obj").is_file() {
                return Err(loc.error(&[b, N("path")], format!("expected a body directory holding body.obj, rig.json and poses.toml, got {}", full.display())));
            }
        }
        for (name, a) in &body.joint_angles {
            if !a.iter().all(|x| x.is_finite()) {
                return Err(loc.error(&[b, N("joint_angles"), N(name.as_str())], format!("expected finite angles in degrees, got {a:?}")));
            }
        }
        if let Some(m) = &body.motion {
            let k = |f: &'static str| [b, N("motion"), N(f)];
            let full = body.motion_path(base, &m.path);
            if !full.is_file() {
                return Err(loc.error(&k("path"), format!("BVH file {} does not exist (relative to the scene file or the body directory)", full.display())));
            }
            pos(&k("speed"), m.speed, "a playback speed")?;
            pos(&k("scale"), m.scale, "metres per unit of the file's positions")?;
            if !(m.start_frame.is_finite() && m.start_frame >= 0.0) {
                return Err(loc.error(&k("start_frame"), format!("expected a frame number >= 0, got {}", m.start_frame)));
            }
            if let Some(r) = &m.retarget {
                let full = body.motion_path(base, r);
                if !full.is_file() {
                    return Err(
                        loc.error(&k("retarget"), format!("joint map {} does not exist (relative to the scene file or the body directory)", full.display()))
                    );
                }
            }
        } else if body.ground {
            return Err(loc.error(&[b, N("ground")], "expected a [body.motion] to stand on the floor (ground = true)"));
        }
        Ok(())
    }

    /// `[[body.keyframe]]`: increasing times, finite placements.
    fn validate_keyframes(&self, loc: &Locator) -> Result<(), SceneError> {
        use Key::{Index as I, Name as N};
        let vec3 = |path: &[Key], v: [f64; 3]| finite_vec3(loc, path, v);
        let b = N("body");
        let body = &self.body;
        let mut last = f64::NEG_INFINITY;
        for (ki, key) in body.keyframes.iter().enumerate() {
            let p = |k: &'static str| [b, N("keyframe"), I(ki), N(k)];
            if !(key.time.is_finite() && key.time >= 0.0 && key.time > last) {
                return Err(loc.error(&p("time"), format!("expected keyframe times >= 0 and increasing, got {}", key.time)));
            }
            last = key.time;
            vec3(&p("translate"), key.translate)?;
            vec3(&p("rotate"), key.rotate)?;
            if key.pose.is_some() && body.kind != BodyKind::Mannequin {
                return Err(loc.error(&p("pose"), "expected joint angles only for kind = \"mannequin\""));
            }
        }
        if body.kind == BodyKind::None && !body.keyframes.is_empty() {
            return Err(loc.error(&[b, N("keyframe")], "expected no keyframes without a body"));
        }
        Ok(())
    }
}

fn positive(loc: &Locator, path: &[Key], v: f64, what: &str) -> Result<(), SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(loc.error(path, format!("expected {what} > 0, got {v}")))
    }
}

fn non_negative(loc: &Locator, path: &[Key], v: f64, what: &str) -> Result<(), SceneError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(loc.error(path, format!("expected {what} >= 0, got {v}")))
    }
}

fn finite_vec3(loc: &Locator, path: &[Key], v: [f64; 3]) -> Result<(), SceneError> {
    if finite3(v) {
        Ok(())
    } else {
        Err(loc.error(path, format!("expected three finite numbers, got {v:?}")))
    }
}
