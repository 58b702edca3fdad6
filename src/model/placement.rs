//! Where the pieces start against the body: a garment's panel that starts
//! inside it or within the collision offset is moved out (GarmentCode
//! places its waistbands 2.6–2.8 mm from its own body and some skirts' back
//! panels 22 mm inside it); a hand-placed piece is refused instead, the
//! message naming the scene key that places it.

use super::pieces::{Assembly, PieceError};
use crate::body::BodyPose;
use crate::scene::LoadedScene;
use glam::DVec3;

/// How far a garment's panel was moved to start clear of the body.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlacementMove {
    /// The panel (the model's piece name).
    pub piece: String,
    /// The garment's pattern file, as the scene names it.
    pub garment: String,
    /// m.
    pub distance_m: f64,
    /// Unit direction it was moved along (the body's outward normal at its deepest vertex, summed over moves).
    pub direction: [f64; 3],
    /// Vertices then pushed out one by one, where no move of the whole
    /// panel cleared it (a collar or hood round the neck), and the farthest push, m.
    pub vertices_pushed: usize,
    pub max_push_m: f64,
}

/// A moved panel ends this many collision offsets clear of the body at its
/// nearest vertex, so its first step does not start in contact.
const CLEARANCE_OFFSETS: f64 = 1.5;

/// Moves of one panel at most: each along the body's normal at the deepest
/// vertex, so a panel wrapped round a curve needs a few.
const MAX_MOVES: usize = 16;

/// Passes of vertex pushes at most.
const PUSH_PASSES: usize = 4;

/// How far the moves may take a panel in all, m (a sampled design's hood
/// starts 9 cm inside the head: moved whole, its seams pull it back; pushed
/// out vertex by vertex that far, it tore and blew up); past this its
/// vertices are pushed out one by one instead.
const MAX_PANEL_MOVE: f64 = 0.12;

/// The vertex of `range` nearest the body (or deepest inside), if nearer than `offset`: (vertex, signed distance, body normal).
fn nearest_within(asm: &Assembly, range: std::ops::Range<usize>, pose: &BodyPose, offset: f64) -> Option<(usize, f64, DVec3)> {
    asm.x[range]
        .iter()
        .enumerate()
        .filter_map(|(v, p)| pose.query(*p).map(|q| (v, q.distance, q.normal)))
        .filter(|(_, d, _)| *d < offset)
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Moves every garment panel that starts nearer the body than the collision
/// offset out along the body's normal at its deepest vertex, until it is
/// `CLEARANCE_OFFSETS` offsets clear; where `MAX_MOVES` moves of the whole
/// panel, `MAX_PANEL_MOVE` in all, do not clear it (a panel round the neck: clearing one side pushes
/// the other in), its vertices still too near are pushed out one by one
/// along the body's normal (a few mm: GarmentCode puts collars 5 to 13 mm
/// inside its body's neck). Returns what moved. Pieces placed by hand are
/// left for `check_clear_of_body` to refuse.
pub(super) fn move_garments_clear_of_body(scene: &LoadedScene, asm: &mut Assembly, pose: &BodyPose) -> Vec<PlacementMove> {
    let offset = scene.scene.collision.offset;
    let mut moves = Vec::new();
    for (ci, piece) in asm.pieces.clone().iter().enumerate() {
        let Some(garment) = &scene.scene.cloths[ci].garment else { continue };
        let range = piece.first as usize..(piece.first + piece.count) as usize;
        let mut total = DVec3::ZERO;
        for _ in 0..MAX_MOVES {
            let Some((_, d, n)) = nearest_within(asm, range.clone(), pose, offset) else { break };
            let step = n * (CLEARANCE_OFFSETS * offset - d);
            if (total + step).length() > MAX_PANEL_MOVE {
                break;
            }
            asm.x[range.clone()].iter_mut().for_each(|p| *p += step);
            total += step;
        }
        // A push along one normal can bring a vertex near another part (an ear): a few passes.
        let (mut vertices_pushed, mut max_push_m) = (0, 0.0f64);
        for pass in 0..PUSH_PASSES {
            // Each pass pushes farther: one that lands near another part is taken past it.
            let (n, m) = push_vertices_out(asm, range.clone(), pose, offset, CLEARANCE_OFFSETS * offset * (pass + 1) as f64);
            if n == 0 {
                break;
            }
            vertices_pushed += n;
            max_push_m = max_push_m.max(m);
        }
        if total != DVec3::ZERO || vertices_pushed > 0 {
            moves.push(PlacementMove {
                piece: piece.name.clone(),
                garment: garment.clone(),
                distance_m: total.length(),
                direction: total.normalize_or_zero().to_array(),
                vertices_pushed,
                max_push_m,
            });
        }
    }
    moves
}

/// Each vertex of `range` nearer the body than `offset` put `clearance` (m)
/// out along the body's normal there: (how many, the farthest push, m).
fn push_vertices_out(asm: &mut Assembly, range: std::ops::Range<usize>, pose: &BodyPose, offset: f64, clearance: f64) -> (usize, f64) {
    let (mut count, mut farthest) = (0, 0.0f64);
    for p in &mut asm.x[range] {
        if let Some(q) = pose.query(*p).filter(|q| q.distance < offset) {
            let push = clearance - q.distance;
            *p = q.point + q.normal * clearance;
            count += 1;
            farthest = farthest.max(push);
        }
    }
    (count, farthest)
}

/// Every piece must start at least the collision offset outside the
/// body (grid pieces too): the response would push a vertex inside out
/// through the cloth, and one within the offset starts in contact.
pub(super) fn check_clear_of_body(
    scene: &LoadedScene,
    asm: &Assembly,
    pose: &BodyPose,
    piece_error: &impl Fn(usize, &str, String) -> PieceError,
) -> Result<(), PieceError> {
    let offset = scene.scene.collision.offset;
    for (ci, piece) in asm.pieces.iter().enumerate() {
        let range = piece.first as usize..(piece.first + piece.count) as usize;
        // The deepest vertex is the one to name.
        if let Some((v, d, _)) = nearest_within(asm, range.clone(), pose, offset) {
            let p = asm.x[range.start + v];
            let cloth = &scene.scene.cloths[ci];
            let key = if cloth.wrap.is_some() { "wrap" } else { "origin" };
            let where_ = if d < 0.0 { format!("{:.1} mm inside the body", -d * 1e3) } else { format!("only {:.1} mm from the body", d * 1e3) };
            let whose = match &cloth.garment {
                Some(g) => format!("panel `{}` of garment {g} still starts too near the body after it was moved out", piece.name),
                None => format!("piece `{}` starts too near the body", piece.name),
            };
            let message = format!(
                "{whose}: its vertex {v}, at [{:.3}, {:.3}, {:.3}] m, is {where_} (at least the collision offset, {:.1} mm, is needed): place it clear of the body",
                p.x,
                p.y,
                p.z,
                offset * 1e3
            );
            return Err(piece_error(ci, key, message));
        }
    }
    Ok(())
}

/// How far a garment was lifted so its seams are not pulled shut through the body.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SeamLift {
    /// The garment's pattern file, as the scene names it.
    pub garment: String,
    /// m, against gravity.
    pub lift_m: f64,
    /// Its seam pairs whose straight line ran through the body or within
    /// `LINE_CLEARANCE` of it where it started, and of them those the lift cleared.
    pub pairs_through: usize,
    pub pairs_cleared: usize,
}

/// Lifts tried, m: a seam pair's line through the body is cleared by the
/// least of these that clears it.
const LIFT_STEP: f64 = 0.01;
const MAX_LIFT: f64 = 0.15;

/// How far a seam pair's line is to clear the body, m: pulled shut along a
/// line that grazes it, a strap still catches the shoulder's front and
/// slides down (the pencil dress: lifted just clear, 4 cm, its shoulder
/// seams closed under the arms; lifted 8 cm, on the shoulders).
const LINE_CLEARANCE: f64 = 0.03;

/// Whether the straight line between `a` and `b`, both shifted by `shift`,
/// passes within `LINE_CLEARANCE` of the body (sampled every 1 cm, its ends excluded).
fn line_through_body(pose: &BodyPose, a: DVec3, b: DVec3, shift: DVec3) -> bool {
    let n = ((b - a).length() / 0.01).ceil() as usize;
    (1..n).any(|k| pose.query(a.lerp(b, k as f64 / n as f64) + shift).is_some_and(|q| q.distance < LINE_CLEARANCE))
}

/// The least lift (a multiple of `LIFT_STEP` up to `MAX_LIFT`, along `up`)
/// that takes the line between `a` and `b` clear of the body; `Some(0)`
/// when it is clear already, `None` when no lift clears it.
fn least_lift(pose: &BodyPose, a: DVec3, b: DVec3, up: DVec3) -> Option<f64> {
    let steps = (MAX_LIFT / LIFT_STEP).round() as usize;
    (0..=steps).map(|k| k as f64 * LIFT_STEP).find(|&h| !line_through_body(pose, a, b, up * h))
}

/// Lifts each garment (every panel of one `[[garment]]` together) by the
/// least that takes the straight lines of its seam pairs out of the body,
/// where a lift can: GarmentCode places its panels for its own start
/// (every stitch collapsed to its midpoint), so a shoulder seam's two ends
/// face each other through the shoulder, and pulled shut from there the
/// strap slides down the chest and the seam closes under the arm
/// (measured: docs/results/dress.md). Lines no lift clears (under an arm)
/// are left to the sewing. Hand-placed pieces are never moved.
pub(super) fn lift_garments_clear_of_seam_lines(scene: &LoadedScene, asm: &mut Assembly, pose: &BodyPose, pairs: &[super::SeamPair]) -> Vec<SeamLift> {
    let sc = &scene.scene;
    let g = DVec3::from(sc.simulation.gravity);
    let up = if g.length() > 0.0 { -g.normalize() } else { DVec3::Y };
    let piece_of = |v: u32| asm.pieces.iter().position(|p| (p.first..p.first + p.count).contains(&v));
    let mut garments: Vec<&String> = sc.cloths.iter().filter(|c| c.clear_seam_lines).filter_map(|c| c.garment.as_ref()).collect();
    garments.dedup();
    let mut lifts = Vec::new();
    for garment in garments {
        let of_garment = |v: u32| piece_of(v).is_some_and(|ci| sc.cloths[ci].garment.as_ref() == Some(garment));
        let needed: Vec<Option<f64>> = pairs
            .iter()
            .filter(|p| of_garment(p.a) && of_garment(p.b))
            .map(|p| least_lift(pose, asm.x[p.a as usize], asm.x[p.b as usize], up))
            .filter(|h| *h != Some(0.0))
            .collect();
        if needed.is_empty() {
            continue;
        }
        let lift = needed.iter().flatten().fold(0.0, |a: f64, b| a.max(*b));
        if lift > 0.0 {
            for (ci, piece) in asm.pieces.iter().enumerate() {
                if sc.cloths[ci].garment.as_ref() == Some(garment) {
                    asm.x[piece.first as usize..(piece.first + piece.count) as usize].iter_mut().for_each(|p| *p += up * lift);
                }
            }
        }
        let cleared = needed.iter().filter(|h| h.is_some()).count();
        lifts.push(SeamLift { garment: garment.clone(), lift_m: lift, pairs_through: needed.len(), pairs_cleared: cleared });
    }
    lifts
}

/// What placing the garments did.
#[derive(Debug, Clone, Default)]
pub(super) struct Placed {
    pub moves: Vec<PlacementMove>,
    pub lifts: Vec<SeamLift>,
    pub wraps: Vec<super::body_wrap::PanelWrap>,
}

/// Places the garments against the body: panels rolled round it where
/// asked, garments lifted clear of their seam lines where asked, panels
/// moved out of it. A rolled panel that ends passing through another (two
/// hood halves rolled round the head, then moved out of it into each other)
/// or still too near the body is left flat and the whole placement done again.
pub(super) fn place_garments(scene: &LoadedScene, asm: &mut Assembly, pose: &BodyPose, outlines: &[Option<crate::pattern::Outline>]) -> Placed {
    let sc = &scene.scene;
    let start = asm.x.clone();
    let mut keep_flat = Vec::new();
    loop {
        asm.x.copy_from_slice(&start);
        let wraps = super::body_wrap::wrap_garments_round_body(scene, asm, pose, &keep_flat);
        let mut lifts = Vec::new();
        if sc.cloths.iter().any(|c| c.clear_seam_lines) {
            // Where the pairs are matched does not move with the lift: match them here once.
            let provisional = super::pieces::seams(scene, &asm.pieces, outlines, &asm.x, &asm.mass);
            lifts = lift_garments_clear_of_seam_lines(scene, asm, pose, &provisional.pairs);
        }
        let moves = move_garments_clear_of_body(scene, asm, pose);
        let misplaced = misplaced_rolls(scene, asm, pose, &wraps);
        if misplaced.is_empty() {
            return Placed { moves, lifts, wraps };
        }
        keep_flat.extend(misplaced);
    }
}

/// The rolled panels that, once placed, pass through another panel, or
/// that moving out did not take clear of the body (a sampled design's
/// sleeve rolled round its arm ends 5 mm inside the armpit; flat, it is moved
/// clear): those to leave flat.
fn misplaced_rolls(scene: &LoadedScene, asm: &Assembly, pose: &BodyPose, wraps: &[super::body_wrap::PanelWrap]) -> Vec<usize> {
    if wraps.is_empty() {
        // Nothing rolled: the overlap check is the model's own, once.
        return Vec::new();
    }
    let offset = scene.scene.collision.offset;
    let mut misplaced: Vec<usize> = match asm.first_overlap() {
        Some((a, b, _)) => [a, b].into_iter().filter(|p| wraps.iter().any(|w| w.index == *p)).collect(),
        None => Vec::new(),
    };
    for w in wraps {
        let piece = &asm.pieces[w.index];
        if nearest_within(asm, piece.first as usize..(piece.first + piece.count) as usize, pose, offset).is_some() {
            misplaced.push(w.index);
        }
    }
    misplaced
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::Primitive;

    fn sphere(radius: f64) -> BodyPose {
        BodyPose { primitives: vec![Primitive::Sphere { center: DVec3::ZERO, radius }], ..Default::default() }
    }

    /// A line through a 10 cm ball is lifted by the least multiple of 1 cm
    /// that takes it 3 cm clear (13 cm); one already clear is not lifted,
    /// and one no lift in reach clears is left as it is.
    #[test]
    fn a_seam_line_through_the_body_is_lifted_by_the_least_that_clears_it() {
        let (a, b) = (DVec3::new(-0.3, 0.0, 0.0), DVec3::new(0.3, 0.0, 0.0));
        let lift = least_lift(&sphere(0.1), a, b, DVec3::Y).expect("a lift clears it");
        assert!((lift - 0.13).abs() < 1e-9, "lifted {lift} m");
        assert!(!line_through_body(&sphere(0.1), a, b, DVec3::Y * lift));
        assert!(line_through_body(&sphere(0.1), a, b, DVec3::Y * (lift - LIFT_STEP)));
        let above = DVec3::Y * 0.2;
        assert_eq!(least_lift(&sphere(0.1), a + above, b + above, DVec3::Y), Some(0.0));
        assert_eq!(least_lift(&sphere(0.5), a, b, DVec3::Y), None);
    }
}
