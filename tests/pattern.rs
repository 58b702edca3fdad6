//! Sewing-pattern pieces: the mesher's output, springs and masses from the
//! flat pattern, seams of unequal length closing, placement round the body,
//! the shipped T-shirt sewn on the cpu, and bad inputs.
mod common;
use clothbench::model::{Model, SpringKind};
use clothbench::pattern::{self, outline::inside_polygon, Loop, Outline};
use clothbench::scene::{CollisionMethod, LoadedScene};
use common::*;
use glam::DVec2;
use std::path::{Path, PathBuf};
use std::process::Command;

fn l_shape_with_hole() -> Outline {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let outer = Loop::polygon(vec![p(0.0, 0.0), p(0.6, 0.0), p(0.6, 0.25), p(0.25, 0.25), p(0.25, 0.5), p(0.0, 0.5)]);
    let hole = Loop::polygon(vec![p(0.08, 0.08), p(0.16, 0.08), p(0.16, 0.16), p(0.08, 0.16)]);
    Outline { outer, holes: vec![hole] }.validated().unwrap()
}

fn tri_area(m: &pattern::PatternMesh, t: &[u32; 3]) -> f64 {
    let [a, b, c] = t.map(|v| m.points[v as usize]);
    0.5 * (b - a).perp_dot(c - a)
}

/// Every triangle counter-clockwise and inside the outline, edges within a
/// factor of the target, the triangles' areas summing to the outline's,
/// with and without the boundary layer.
fn check_mesh(outline: &Outline, h: f64, area_tolerance: f64) -> pattern::PatternMesh {
    check_mesh_rows(outline, h, area_tolerance, pattern::BoundaryRows::Layer);
    check_mesh_rows(outline, h, area_tolerance, pattern::BoundaryRows::Lattice)
}

fn check_mesh_rows(outline: &Outline, h: f64, area_tolerance: f64, rows: pattern::BoundaryRows) -> pattern::PatternMesh {
    let m = pattern::mesh(outline, h, &[], rows).unwrap();
    let mut total = 0.0;
    let (mut shortest, mut longest) = (f64::INFINITY, 0.0f64);
    for t in &m.triangles {
        let a = tri_area(&m, t);
        assert!(a > 0.0, "triangle {t:?} is not counter-clockwise (area {a})");
        total += a;
        let centroid = t.iter().map(|&v| m.points[v as usize]).sum::<DVec2>() / 3.0;
        assert!(outline.contains(centroid), "triangle {t:?} lies outside the outline (centroid {centroid})");
        for k in 0..3 {
            let l = (m.points[t[k] as usize] - m.points[t[(k + 1) % 3] as usize]).length();
            shortest = shortest.min(l);
            longest = longest.max(l);
        }
    }
    eprintln!("{rows:?}: {} vertices, {} triangles, edges {:.3} h .. {:.3} h", m.points.len(), m.triangles.len(), shortest / h, longest / h);
    assert!(shortest > 0.3 * h && longest < 1.8 * h, "edges from {shortest} to {longest} m at target {h} m");
    assert!((total - outline.area()).abs() <= area_tolerance * outline.area(), "triangles cover {total} m^2, the outline {} m^2", outline.area());
    // Every vertex on a triangle lies in the outline or on its boundary.
    let outer = outline.outer.points();
    for (i, p) in m.points.iter().enumerate() {
        if !m.boundary[i] {
            assert!(inside_polygon(&outer, *p), "free vertex {i} at {p} outside");
        }
    }
    m
}

#[test]
fn mesher_fills_a_polygon_with_a_hole_inside_at_the_target_edge_length() {
    let o = l_shape_with_hole();
    check_mesh(&o, 0.03, 1e-9);
    check_mesh(&o, 0.012, 1e-9);
}

#[test]
fn mesher_fills_the_tshirt_pattern_curves_included() {
    let text = std::fs::read_to_string(scene_path("patterns/tshirt").with_extension("svg")).unwrap();
    for id in ["front", "back", "sleeve_left"] {
        let o = pattern::svg::outline_from_svg(&text, id, 0.001).unwrap().validated().unwrap();
        // Curved edges are resampled by chords: the area is the outline's to within the chord sag.
        check_mesh(&o, 0.02, 5e-3);
    }
}

const SQUARE: &str = r#"description = "a pattern square and a grid square"
[simulation]
dt = 0.0005
steps = 10
gravity = [0.0, 0.0, 0.0]
[[cloth]]
name = "pattern"
stretch = 50.0
bend = 1.0
origin = [0.0, 0.0, 0.0]
[cloth.pattern]
outline = [[0.0, 0.0], [0.4, 0.0], [0.4, 0.4], [0.0, 0.4]]
edge_length = 0.04
density = 0.2
[[cloth]]
name = "grid"
grid = [11, 11]
spacing = 0.04
origin = [1.0, 0.0, 0.0]
mass = 0.032
stretch = 50.0
shear = 10.0
bend = 1.0
"#;

#[test]
fn meshed_square_springs_rest_as_the_grid_pieces_do() {
    let model = Model::build(&from_text(SQUARE)).unwrap();
    let [p, g] = [&model.pieces[0], &model.pieces[1]];
    let of = |piece: &clothbench::model::Piece, kind: SpringKind| -> Vec<f64> {
        let r = piece.first..piece.first + piece.count;
        model.springs.iter().filter(|s| s.kind == kind && r.contains(&s.i)).map(|s| s.rest).collect()
    };
    let grid_stretch = of(g, SpringKind::Stretch);
    assert!(grid_stretch.iter().all(|r| (r - 0.04).abs() < 1e-12));
    // The pattern's boundary is resampled at the grid's spacing: its boundary springs rest at exactly 0.04 m.
    // Boundary edges: consecutive vertices along the outline's edges.
    let boundary: std::collections::HashSet<(u32, u32)> = match &p.shape {
        clothbench::model::PieceShape::Pattern { edge_vertices } => {
            edge_vertices.iter().flat_map(|e| e.windows(2).map(|w| (w[0].min(w[1]), w[0].max(w[1])))).collect()
        }
        _ => unreachable!(),
    };
    let pattern_stretch: Vec<&clothbench::model::Spring> =
        model.springs.iter().filter(|s| s.kind == SpringKind::Stretch && (p.first..p.first + p.count).contains(&s.i)).collect();
    let on_boundary: Vec<f64> = pattern_stretch.iter().filter(|s| boundary.contains(&(s.i.min(s.j), s.i.max(s.j)))).map(|s| s.rest).collect();
    assert_eq!(on_boundary.len(), 40, "10 steps a side");
    assert!(on_boundary.iter().all(|r| (r - 0.04).abs() < 1e-12), "{on_boundary:?}");
    // Inside, near-equilateral triangles at the same target: the median edge within 10% of the grid's.
    let mut rest = of(p, SpringKind::Stretch);
    rest.sort_by(f64::total_cmp);
    let median = rest[rest.len() / 2];
    assert!((median - 0.04).abs() < 0.004, "median stretch rest {median}");
    // Bend springs span two triangles: between one and two and a half edges.
    assert!(of(p, SpringKind::Bend).iter().all(|r| *r > 0.04 && *r < 0.1));
    assert!(of(p, SpringKind::Shear).is_empty(), "pattern pieces have no shear springs");
    // Masses: density times area, as the grid's mass over its area, where
    // no vertex is floored (`mass_floor = 0`); the default floor tops up
    // the four right-angled corners (a sixth of h² each, under 0.2 of a
    // regular vertex's 0.87 h²) by under 0.1 %.
    let mass = |model: &Model, piece: &clothbench::model::Piece| model.mass[piece.first as usize..(piece.first + piece.count) as usize].iter().sum::<f64>();
    let exact = Model::build(&from_text(&SQUARE.replace("density = 0.2", "density = 0.2\nmass_floor = 0.0"))).unwrap();
    assert!((mass(&exact, p) - 0.032).abs() < 1e-12 && (mass(&exact, g) - 0.032).abs() < 1e-12);
    assert!(mass(&model, p) >= 0.032 && mass(&model, p) < 0.032 * 1.001, "{}", mass(&model, p));
    // No two limited springs of a class share a vertex (greedy colouring).
    for c in 1..model.limit_classes() {
        let range = model.limit_colour_offsets[c] as usize..model.limit_colour_offsets[c + 1] as usize;
        let mut seen = std::collections::HashSet::new();
        for &(i, j, _) in &model.limited_springs[range] {
            assert!(seen.insert(i) && seen.insert(j), "class {c} moves vertex {i} or {j} twice");
        }
    }
}

/// Two pieces side by side in the plane z = 0, 6 cm apart, sewn along
/// edges of different lengths: `a`'s right edge is 0.30 m, `b`'s left edge
/// 0.36 m (ease), meshed at different edge lengths.
const EASE: &str = r#"description = "two pattern pieces sewn along edges of unequal length"
[simulation]
dt = 0.0005
steps = 1200
gravity = [0.0, 0.0, 0.0]
[[cloth]]
name = "a"
stretch = 40.0
bend = 0.5
damping = 0.0005
origin = [0.0, 0.0, 0.0]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 1.0, 0.0]
[cloth.pattern]
outline = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.3], [0.0, 0.3]]
edge_length = 0.025
density = 0.2
edges = { right = [1, 2] }
[[cloth]]
name = "b"
stretch = 40.0
bend = 0.5
damping = 0.0005
origin = [0.26, -0.03, 0.0]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 1.0, 0.0]
[cloth.pattern]
outline = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.36], [0.0, 0.36]]
edge_length = 0.035
density = 0.2
edges = { left = [3, 0] }
[[seam]]
a = { cloth = "a", edge = "right" }
b = { cloth = "b", edge = "left" }
reverse = true
"#;

#[test]
fn seams_of_unequal_length_close_within_a_bound_number_of_steps() {
    let scene = from_text(EASE);
    let model = Model::build(&scene).unwrap();
    // Both sides get the same number of vertices: the larger count at the two edge lengths (0.30/0.025 = 12 steps).
    assert_eq!(model.seams.len(), 13);
    let (a, b) = (model.seams[0], model.seams[12]);
    let gap = |m: &Model, p: clothbench::model::SeamPair| (m.rest_positions[p.b as usize] - m.rest_positions[p.a as usize]).length();
    // Paired by arclength, reversed: bottom with bottom, top with top.
    assert!((gap(&model, a) - (0.06f64.powi(2) + 0.03f64.powi(2)).sqrt()).abs() < 1e-9, "{}", gap(&model, a));
    assert!((gap(&model, b) - (0.06f64.powi(2) + 0.03f64.powi(2)).sqrt()).abs() < 1e-9, "{}", gap(&model, b));
    let (model, out) = run_scene(&scene, CollisionMethod::Exact, 1200);
    let s = &out.summary;
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(s.seams_open, 0, "{} of {} pairs open after 1200 steps", s.seams_open, s.seam_pairs);
    let closed = s.seams_closed_s.expect("closed");
    assert!(closed < 0.5, "seams closed only at {closed} s");
    eprintln!("ease seam closed at {closed:.4} s simulated, {:.3} s wall", s.seams_closed_wall_s.unwrap());
    for p in &model.seams {
        assert!((out.state.x[p.a as usize] - out.state.x[p.b as usize]).length() < 1e-9);
    }
    // The longer side is gathered onto the shorter: the sewn seam is shorter than b's edge.
    let top = (out.state.x[model.seams[12].a as usize] - out.state.x[model.seams[0].a as usize]).length();
    assert!(top < 0.36 * 1.01, "{top}");
}

fn clothbench(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_clothbench")).current_dir(dir).args(args).output().expect("binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("clothbench-pattern-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs scene text from `dir`; checks exit 2 and nothing on stdout; returns stderr.
fn refused(dir: &Path, text: &str) -> String {
    std::fs::write(dir.join("scene.toml"), text).unwrap();
    let out = clothbench(dir, &["run", "scene.toml", "--json", "--export-obj", "out.obj"]);
    let e = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(out.stdout.is_empty(), "nothing on stdout: {e}");
    assert!(!dir.join("out.obj").exists(), "nothing written: {e}");
    e
}

const SPHERE_WRAP: &str = r#"description = "a pattern piece wrapped round a sphere"
[simulation]
dt = 0.0005
steps = 5
[body]
kind = "sphere"
center = [0.0, 1.0, 0.0]
radius = 0.2
[[cloth]]
name = "wrapper"
stretch = 40.0
bend = 0.5
wrap = { origin = [0.0, 0.9, 0.0], radius = 0.25 }
[cloth.pattern]
outline = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.2], [0.0, 0.2]]
edge_length = 0.04
density = 0.2
"#;

#[test]
fn a_piece_placed_inside_the_body_is_refused_naming_it() {
    let dir = temp_dir("inside");
    // Clear of the sphere at radius 0.25: it builds.
    Model::build(&from_text(SPHERE_WRAP)).unwrap();
    let e = refused(&dir, &SPHERE_WRAP.replace("radius = 0.25", "radius = 0.15"));
    assert!(e.contains("scene.toml") && e.contains("cloth[0].wrap") && e.contains("`wrapper`") && e.contains("inside the body"), "{e}");
}

/// Start placement checked for real (issue 34, item 5): a grid piece too
/// within the collision offset of the body, two pieces that start through
/// each other, and a wrap whose arc passes 360 degrees are refused, naming
/// the piece and the vertex; nothing runs.
#[test]
fn a_start_too_near_the_body_overlapping_pieces_and_a_wrap_past_a_full_turn_are_refused() {
    let dir = temp_dir("start");
    let sphere = std::fs::read_to_string(scene_path("drop-sphere")).unwrap();
    // The sheet's middle 1 mm above the sphere (offset 2 mm): a grid piece.
    let e = refused(&dir, &sphere.replace("origin = [-0.31, 0.3, 0.31]", "origin = [-0.31, 0.201, 0.31]"));
    assert!(e.contains("cloth[0].origin") && e.contains("`sheet`") && e.contains("vertex") && e.contains("from the body") && e.contains("2.0 mm"), "{e}");
    let e = refused(&dir, &sphere.replace("origin = [-0.31, 0.3, 0.31]", "origin = [-0.31, 0.15, 0.31]"));
    assert!(e.contains("`sheet`") && e.contains("inside the body"), "{e}");
    // A second sheet standing up through the first.
    let crossing = sphere.replace(
        "[body]",
        "[[cloth]]\nname = \"upright\"\ngrid = [8, 8]\nspacing = 0.02\norigin = [0.005, 0.37, 0.005]\nu_axis = [0.0, 0.0, -1.0]\nv_axis = [0.0, -1.0, 0.0]\nmass = 0.1\nstretch = 80.0\nshear = 30.0\nbend = 4.0\ndamping = 0.003\n\n[body]",
    );
    let e = refused(&dir, &crossing);
    assert!(e.contains("`sheet`") && e.contains("`upright`") && e.contains("overlapping") && e.contains("vertices"), "{e}");
    // Apart, the two sheets build.
    Model::build(&from_text(&crossing.replace("origin = [0.005, 0.37, 0.005]", "origin = [0.005, 0.6, 0.005]"))).unwrap();
    // 0.5 m wide round a 5 cm cylinder: 573 degrees.
    let e = refused(&dir, &SPHERE_WRAP.replace("radius = 0.25", "radius = 0.05").replace("center = [0.0, 1.0, 0.0]", "center = [0.0, 3.0, 0.0]"));
    assert!(e.contains("cloth[0].wrap.radius") && e.contains("`wrapper`") && e.contains("more than 360"), "{e}");
}

#[test]
fn bad_pattern_inputs_exit_2_naming_file_and_field() {
    let dir = temp_dir("bad");
    let square = "outline = [[0.0, 0.0], [0.4, 0.0], [0.4, 0.4], [0.0, 0.4]]";
    // A self-intersecting outline.
    let e = refused(&dir, &SQUARE.replace(square, "outline = [[0.0, 0.0], [0.4, 0.0], [0.4, 0.2], [0.2, -0.2], [0.0, 0.4]]"));
    assert!(e.contains("scene.toml:") && e.contains("cloth[0].pattern.outline") && e.contains("crosses"), "{e}");
    // A hole outside its piece.
    let e = refused(&dir, &SQUARE.replace(square, &format!("{square}\nholes = [[[0.3, 0.3], [0.5, 0.3], [0.5, 0.5]]]")));
    assert!(e.contains("cloth[0].pattern.holes") && e.contains("hole 0 inside its piece"), "{e}");
    // A seam run past the outline's end.
    let e = refused(&dir, &EASE.replace("a = { cloth = \"a\", edge = \"right\" }", "a = { cloth = \"a\", corners = [1, 4] }"));
    assert!(e.contains("seam[0].a.corners") && e.contains("0..4"), "{e}");
    let e = refused(&dir, &EASE.replace("edges = { right = [1, 2] }", "edges = { right = [1, 7] }"));
    assert!(e.contains("cloth[0].pattern.edges.right") && e.contains("0..4"), "{e}");
    // An unknown edge name.
    let e = refused(&dir, &EASE.replace("edge = \"left\"", "edge = \"lft\""));
    assert!(e.contains("seam[0].b.edge") && e.contains("(left)"), "{e}");
    // An unreadable SVG, a missing one, and one without the id.
    let svg_piece = |file: &str, id: &str| SQUARE.replace(square, &format!("svg = \"{file}\"\nsvg_id = \"{id}\""));
    std::fs::write(dir.join("broken.svg"), "<svg xmlns=\"http://www.w3.org/2000/svg\"><path id=\"p\" d=\"M 0 0 L").unwrap();
    let e = refused(&dir, &svg_piece("broken.svg", "p"));
    assert!(e.contains("cloth[0].pattern.svg") && e.contains("broken.svg"), "{e}");
    let e = refused(&dir, &svg_piece("nowhere.svg", "p"));
    assert!(e.contains("cloth[0].pattern.svg") && e.contains("nowhere.svg") && e.contains("cannot read"), "{e}");
    std::fs::write(dir.join("other.svg"), "<svg xmlns=\"http://www.w3.org/2000/svg\"><rect id=\"front\" width=\"100\" height=\"50\" fill=\"red\"/></svg>")
        .unwrap();
    let e = refused(&dir, &svg_piece("other.svg", "back"));
    assert!(e.contains("other.svg") && e.contains("no element with id `back`") && e.contains("front"), "{e}");
    // Grid keys on a pattern piece, and no outline at all.
    let e = refused(&dir, &SQUARE.replacen("stretch = 50.0", "stretch = 50.0\nmass = 0.1", 1));
    assert!(e.contains("cloth[0].mass") && e.contains("density"), "{e}");
    let e = refused(&dir, &SQUARE.replace(square, ""));
    assert!(e.contains("cloth[0].pattern.outline"), "{e}");
    // A mass floor past a whole vertex's mass.
    let e = refused(&dir, &SQUARE.replace("density = 0.2", "density = 0.2\nmass_floor = 1.5"));
    assert!(e.contains("cloth[0].pattern.mass_floor") && e.contains("from 0 to 1, got 1.5"), "{e}");
}

#[test]
fn an_svg_piece_reads_from_the_file_and_replays_from_the_recording_alone() {
    let dir = temp_dir("svg-replay");
    let svg = std::fs::read_to_string(scene_path("patterns/tshirt").with_extension("svg")).unwrap();
    std::fs::write(dir.join("shirt.svg"), svg).unwrap();
    let text = SQUARE
        .replace("outline = [[0.0, 0.0], [0.4, 0.0], [0.4, 0.4], [0.0, 0.4]]", "svg = \"shirt.svg\"\nsvg_id = \"sleeve_left\"")
        .replace("edge_length = 0.04", "edge_length = 0.05");
    std::fs::write(dir.join("scene.toml"), &text).unwrap();
    let out = clothbench(&dir, &["run", "scene.toml", "--steps", "20", "--mcap", "r.mcap"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The recording carries the SVG's text: it replays with the file gone.
    std::fs::remove_file(dir.join("shirt.svg")).unwrap();
    let out = clothbench(&dir, &["replay", "r.mcap"]);
    assert!(out.status.success(), "{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
}

#[test]
fn tshirt_sews_every_seam_shut_on_the_body_within_tau_on_the_cpu() {
    let scene = load("tshirt");
    let steps = scene.scene.simulation.steps;
    let (model, out) = run_scene(&scene, CollisionMethod::Exact, steps);
    let s = &out.summary;
    eprintln!(
        "tshirt: {} vertices, {} seam pairs, {} open; closed at {:?} s ({:?} s wall); strain at the end {:.4}, penetrating {}",
        s.vertices, s.seam_pairs, s.seams_open, s.seams_closed_s, s.seams_closed_wall_s, s.final_strain, s.penetrating
    );
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(model.pieces.len(), 4);
    assert!(s.vertices > 2000, "a few thousand vertices, got {}", s.vertices);
    assert_eq!(s.seams_open, 0, "{} of {} seam pairs open", s.seams_open, s.seam_pairs);
    assert!(s.final_strain <= model.sim.tau + 0.01, "strain {} at rest", s.final_strain);
    assert_eq!(s.penetrating, 0);
}

/// The paper's failure case on a garment: the forearm in front of the torso
/// hides the dress from the front map. Rays sew it with nothing missed;
/// image space judges the hidden dress inside the body and throws it in
/// front of the forearm at the first step, which is caught and reported.
#[test]
fn dress_behind_the_forearm_is_sewn_by_rays_and_thrown_by_the_maps() {
    let scene = load("dress-occlusion");
    let (_, rays) = run_scene(&scene, CollisionMethod::Rays, 1000);
    let s = &rays.summary;
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!((s.seams_open, s.misses, s.penetrating), (0, 0, 0), "rays: {} open pairs, {} misses, {} penetrating", s.seams_open, s.misses, s.penetrating);
    let (_, image) = run_scene(&scene, CollisionMethod::Image, 20);
    let b = image.blowup.expect("image space flings the hidden dress");
    assert!(b.step <= 2, "caught at step {}", b.step);
    assert!(image.summary.blowup.as_deref().is_some_and(|m| m.contains("vertex")), "{:?}", image.summary.blowup);
}

#[test]
fn every_shipped_garment_scene_builds() {
    for name in ["tshirt", "skirt-real", "dress-occlusion"] {
        let m = Model::build(&load(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(m.pieces.iter().all(|p| !p.is_grid()), "{name}");
        let loaded: LoadedScene = load(name);
        assert!(!loaded.scene.seams.is_empty());
    }
}

#[test]
fn tile_and_block_steps_refuse_a_pattern_piece_by_name() {
    let model = Model::build(&from_text(SQUARE)).unwrap();
    for name in ["t1-tile", "t1-tile-8", "t1-tile-8x2", "t1-block", "t2-tile", "t2-tile-32", "t2-tile-1", "t2-block"] {
        let e = clothbench::make_technique(name, &model, CollisionMethod::Image).err().unwrap_or_else(|| panic!("{name} ran a pattern piece"));
        let msg = e.to_string();
        assert!(matches!(e, clothbench::technique::TechniqueError::Unavailable { .. }), "{name}: {msg}");
        assert!(msg.contains("`pattern` is a pattern piece"), "{name}: {msg}");
    }
}

/// Cloth-cloth collision between a garment's layers (front against back
/// under the arms, sleeves against the sides) on the ray method: sewn
/// partners' triangles are no obstacle, and the shirt ends with no edge
/// through a triangle.
#[test]
fn tshirt_layers_collide_with_each_other_on_the_ray_method() {
    let mut scene = load("tshirt");
    scene.scene.collision.method = CollisionMethod::Rays;
    scene.scene.collision.self_collision = true;
    // To rest: on the way (300 to 1000 steps) the back folds through the
    // front beside the left side seam at one spot (9 crossings at 300 steps,
    // 4 at 1000, measured with welded seams); the ray response untangles it
    // by 2000.
    let (model, out) = run_scene(&scene, CollisionMethod::Rays, 2000);
    let s = &out.summary;
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(s.seams_open, 0, "{} of {} pairs open", s.seams_open, s.seam_pairs);
    assert_eq!(s.self_intersections, 0);
    assert_eq!(s.penetrating, 0);
    // Every sewn pair is one point: both ends share a weld root, so no ray
    // of a seam vertex stops on its partner's triangles.
    assert!(model.seams.iter().all(|p| model.weld_root(p.a) == model.weld_root(p.b) && model.weld_root(p.a) != u32::MAX));
}

/// Pinned corners of a pattern piece never move, seams included: `b` is
/// pulled onto `a`, whose far corners are pinned.
#[test]
fn pinned_pattern_corners_stay_put_while_the_seam_closes() {
    let scene = from_text(&EASE.replacen("edges = { right = [1, 2] }", "edges = { right = [1, 2] }\npins = [0, 3]", 1));
    let (model, out) = run_scene(&scene, CollisionMethod::Exact, 1200);
    let pinned: Vec<usize> = (0..model.vertex_count()).filter(|&v| model.is_pinned(v)).collect();
    assert_eq!(pinned.len(), 2);
    for v in pinned {
        assert_eq!(out.state.x[v], model.rest_positions[v], "pinned vertex {v} moved");
    }
    assert_eq!(out.summary.seams_open, 0);
}

/// bench resamples a grid piece: a garment's pattern piece is refused with
/// the way to time it instead, before any work.
#[test]
fn bench_refuses_a_pattern_scene_and_says_how_to_time_it() {
    let dir = temp_dir("bench");
    let out = clothbench(&dir, &["bench", "--scene", "tshirt", "--techniques", "cpu", "--sizes", "8", "--out", "b"]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("`front` is a pattern piece") && e.contains("clothbench run tshirt"), "{e}");
    assert!(!dir.join("b").exists(), "nothing written: {e}");
}

/// A wrap given a clearance instead of a radius fits the cylinder to the
/// body: round a sphere of radius 0.2 m with 1 cm clearance, the piece
/// starts about 0.21 m from the axis, its nearest vertex 1 cm off the sphere.
#[test]
fn a_wrap_with_a_clearance_fits_its_cylinder_to_the_body() {
    let scene = from_text(&SPHERE_WRAP.replace("radius = 0.25 }", "clearance = 0.01 }"));
    let model = Model::build(&scene).unwrap();
    let pose = model.body.at(0.0);
    let nearest = model.rest_positions.iter().map(|p| pose.query(*p).unwrap().distance).fold(f64::INFINITY, f64::min);
    assert!((0.01..0.0105).contains(&nearest), "nearest vertex {nearest} m off the sphere");
    let radius = model.rest_positions.iter().map(|p| glam::DVec2::new(p.x, p.z).length()).fold(0.0, f64::max);
    assert!((0.2..0.2105).contains(&radius), "fitted radius {radius}");
    // Both or neither: refused, naming the table.
    let dir = temp_dir("clearance");
    let e = refused(&dir, &SPHERE_WRAP.replace("radius = 0.25 }", "radius = 0.25, clearance = 0.01 }"));
    assert!(e.contains("cloth[0].wrap") && e.contains("either `radius`"), "{e}");
    let e = refused(&dir, &SPHERE_WRAP.replace("radius = 0.25 }", "clearance = -0.01 }"));
    assert!(e.contains("cloth[0].wrap.clearance"), "{e}");
}

/// A seam told not to match vertex counts keeps each side's own: `a`'s
/// 0.30 m side at 2.5 cm edges has 13 vertices, `b`'s 0.36 m side at 3.5 cm
/// edges 11. Each of `b`'s is paired with one of `a`'s in order along the
/// side (normalised arclength, no two pairs crossing); `a`'s two without a
/// partner slide on the segment between their neighbours' partners, and
/// the seam closes to 4 mm like a matched one.
#[test]
fn a_seam_of_13_vertices_sewn_to_11_pairs_in_order_and_closes_to_4_mm() {
    // The gathering is uneven (one of b's steps takes one of a's, or two
    // where a slides), so the pull must be firmer than the matched seam's:
    // at the default 20 N/m the two pairs at the bottom corner stay 7 mm
    // apart; 200 N/m is still inside the stability bound at this dt.
    let scene = from_text(&EASE.replace("reverse = true", "reverse = true\nmatch_vertices = false\ntolerance = 0.004\nstiffness = 200.0"));
    let model = Model::build(&scene).unwrap();
    let side = |piece: usize| match &model.pieces[piece].shape {
        clothbench::model::PieceShape::Pattern { edge_vertices } => edge_vertices.clone(),
        _ => unreachable!(),
    };
    assert_eq!(side(0)[1].len(), 13, "a's right edge keeps its own 12 steps");
    assert_eq!(side(1)[3].len(), 11, "b's left edge keeps its own 10 steps");
    assert_eq!(model.seams.len(), 11);
    assert_eq!(model.seam_slides.len(), 2);
    // Ends with ends (reversed: bottom with bottom), each vertex once, in order along a's side.
    let a_side = &side(0)[1];
    let order: Vec<usize> = model.seams.iter().map(|p| a_side.iter().position(|v| *v == p.a).expect("on a's side")).collect();
    assert!(order.windows(2).all(|w| w[0] < w[1]), "{order:?}");
    assert_eq!((order[0], *order.last().unwrap()), (0, 12));
    // A slide's segment is the partners of the paired vertices either side of it.
    for sl in &model.seam_slides {
        let k = a_side.iter().position(|v| *v == sl.vertex).expect("a slide is on a's side");
        let partner = |v: u32| model.seams.iter().find(|p| p.b == v).map(|p| a_side.iter().position(|u| *u == p.a).unwrap()).unwrap();
        let (ka, kb) = (partner(sl.a), partner(sl.b));
        assert!(ka < k && k < kb && (0.0..=1.0).contains(&sl.t), "slide {k} between {ka} and {kb} at {}", sl.t);
    }
    let (model, out) = run_scene(&scene, CollisionMethod::Exact, 1200);
    let s = &out.summary;
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(s.seam_pairs, 13);
    assert_eq!(s.seams_open, 0, "{} of {} open", s.seams_open, s.seam_pairs);
    for p in &model.seams {
        assert!((out.state.x[p.a as usize] - out.state.x[p.b as usize]).length() < 1e-9);
    }
    // A slide is set from its ends as each op found them (as the kernels
    // read their input), so it trails the ends' last weld by that op's
    // correction: tens of micrometres, not the 4 mm tolerance.
    for sl in &model.seam_slides {
        let off = (sl.target(&out.state.x) - out.state.x[sl.vertex as usize]).length();
        assert!(off < 1e-4, "slide {} is {off} m off its segment", sl.vertex);
    }
}

/// Two strips 3 cm apart in zero gravity, sewn edge to edge, at `n`
/// vertices per side; `stiffness`: the seam's (N/m), or none given. The
/// sewing speed unbounded: the seam's spring law alone closes it.
fn sewn_strips(n: u32, stiffness: Option<f64>) -> String {
    let spacing = 0.2 / (n - 1) as f64;
    let k = stiffness.map_or(String::new(), |k| format!("stiffness = {k}\n"));
    format!(
        "description = \"two strips sewn\"\n[simulation]\ndt = 0.0005\nsteps = 400\ngravity = [0.0, 0.0, 0.0]\nsewing_speed = 1e9\n{}{}[[seam]]\na = {{ cloth = \"left\", edge = \"i_max\" }}\nb = {{ cloth = \"right\", edge = \"i0\" }}\n{k}",
        grid_strip("left", [n / 2, n], spacing, [0.0, 0.0, 0.0]),
        grid_strip("right", [n / 2, n], spacing, [0.03 + spacing * (n / 2 - 1) as f64, 0.0, 0.0]),
    )
}

/// The seam's closing time, s.
fn closing_time(n: u32, stiffness: Option<f64>) -> f64 {
    let (_, out) = run_scene(&from_text(&sewn_strips(n, stiffness)), CollisionMethod::Exact, 400);
    let s = &out.summary;
    assert_eq!(s.seams_open, 0, "{n}: {} of {} open", s.seams_open, s.seam_pairs);
    s.seams_closed_s.expect("closed")
}

/// A seam without a stiffness pulls per unit of its pair's mass (issue 34,
/// item 4): each pair's k is SEAM_STIFFNESS_PER_KG times its two masses, so
/// refining the mesh changes the closing time much less than a fixed N/m
/// pull does (whose lighter pairs on the finer mesh close faster).
#[test]
fn a_seam_without_a_stiffness_pulls_per_unit_of_mass_and_closes_alike_on_two_meshes() {
    for n in [11, 21] {
        let model = Model::build(&from_text(&sewn_strips(n, None))).unwrap();
        assert_eq!(model.seams.len(), n as usize);
        for g in &model.weld_groups {
            let mass: f64 = g.members.iter().map(|&v| model.mass[v as usize]).sum();
            let k = clothbench::model::SEAM_STIFFNESS_PER_KG * mass;
            assert!((g.stiffness / k - 1.0).abs() < 1e-12, "{n}: group stiffness {} against {k}", g.stiffness);
        }
    }
    let coarse = Model::build(&from_text(&sewn_strips(11, None))).unwrap();
    let fixed = coarse.weld_groups[0].stiffness;
    let per_mass = [closing_time(11, None), closing_time(21, None)];
    let per_spring = [closing_time(11, Some(fixed)), closing_time(21, Some(fixed))];
    let spread = |t: [f64; 2]| (t[1] / t[0] - 1.0).abs();
    eprintln!("closed at {per_mass:?} s per unit of mass, {per_spring:?} s at a fixed {fixed:.2} N/m (11 and 21 vertices a side)");
    assert!(spread(per_mass) < spread(per_spring), "per mass {per_mass:?} against fixed {per_spring:?}");
}
