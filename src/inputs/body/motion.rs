//! BVH motion files (Biovision hierarchy): a joint hierarchy with offsets and
//! channels, then frames of channel values. A small parser (no kept crate
//! takes bytes and gives errors with lines; fuzzed like the other readers),
//! and sampling at a time: frame interpolation, playback speed, start frame.
//!
//! Rotation channels compose in the order listed (`Zrotation Xrotation
//! Yrotation` is Rz·Rx·Ry), about axes aligned with the world at rest, as
//! the skinning convention (`skin.rs`) takes them. Position channels give the
//! joint's position; only the root's are used, as a displacement from its
//! OFFSET.

use glam::{DQuat, DVec3};

/// Most joints, frames and channel values a file may have: bounds that keep
/// a hostile file from exhausting memory or the stack.
const MAX_JOINTS: usize = 1024;
const MAX_DEPTH: usize = 64;
const MAX_VALUES: usize = 50_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Self::Xposition,
            "yposition" => Self::Yposition,
            "zposition" => Self::Zposition,
            "xrotation" => Self::Xrotation,
            "yrotation" => Self::Yrotation,
            "zrotation" => Self::Zrotation,
            _ => return None,
        })
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct MotionJoint {
    pub name: String,
    pub parent: Option<usize>,
    /// Offset from the parent at rest, in the file's units.
    pub offset: DVec3,
    pub channels: Vec<Channel>,
    /// Index of this joint's first value in a frame.
    pub first_value: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub joints: Vec<MotionJoint>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Channel values, one row per frame (degrees for rotations).
    pub frames: Vec<Vec<f64>>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{line}: {message}")]
pub struct ParseError {
    /// Where, as "line N" or "end of file".
    pub line: String,
    pub message: String,
}

/// One joint's pose in a frame: its local rotation, and a position when it has position channels.
#[derive(Debug, Clone, Copy)]
pub struct JointSample {
    pub rotation: DQuat,
    pub position: Option<DVec3>,
}

struct Tokens<'a> {
    items: Vec<(usize, &'a str)>,
    at: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        let items = text.lines().enumerate().flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t))).collect();
        Self { items, at: 0 }
    }
    fn err(&self, message: impl Into<String>) -> ParseError {
        let line = self.items.get(self.at.min(self.items.len().saturating_sub(1))).map_or("end of file".to_string(), |t| format!("line {}", t.0));
        ParseError { line, message: message.into() }
    }
    fn next(&mut self, what: &str) -> Result<&'a str, ParseError> {
        let t = self.items.get(self.at).map(|t| t.1).ok_or_else(|| ParseError { line: "end of file".into(), message: format!("expected {what}") })?;
        self.at += 1;
        Ok(t)
    }
    fn expect(&mut self, word: &str) -> Result<(), ParseError> {
        let t = self.next(&format!("`{word}`"))?;
        if t.eq_ignore_ascii_case(word) {
            Ok(())
        } else {
            self.at -= 1;
            Err(self.err(format!("expected `{word}`, got `{t}`")))
        }
    }
    fn number(&mut self, what: &str) -> Result<f64, ParseError> {
        let t = self.next(what)?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => {
                self.at -= 1;
                Err(self.err(format!("expected {what} (a finite number), got `{t}`")))
            }
        }
    }
    fn peek(&self) -> Option<&'a str> {
        self.items.get(self.at).map(|t| t.1)
    }
}

/// A joint's `{ OFFSET x y z CHANNELS n ... }` after its name: its offset and channels.
fn joint_header(t: &mut Tokens<'_>) -> Result<(DVec3, Vec<Channel>), ParseError> {
    t.expect("{")?;
    t.expect("OFFSET")?;
    let offset = DVec3::new(t.number("an offset x")?, t.number("an offset y")?, t.number("an offset z")?);
    t.expect("CHANNELS")?;
    let n = t.number("a channel count")?;
    if !(n >= 0.0 && n <= 6.0 && n.fract() == 0.0) {
        t.at -= 1;
        return Err(t.err(format!("expected a channel count from 0 to 6, got {n}")));
    }
    let mut channels = Vec::new();
    for _ in 0..n as usize {
        let c = t.next("a channel name")?;
        channels.push(Channel::parse(c).ok_or_else(|| {
            t.at -= 1;
            t.err(format!("expected a channel (Xposition .. Zrotation), got `{c}`"))
        })?);
    }
    Ok((offset, channels))
}

/// The HIERARCHY section: every joint, parents before children.
fn hierarchy(t: &mut Tokens<'_>) -> Result<Vec<MotionJoint>, ParseError> {
    t.expect("HIERARCHY")?;
    t.expect("ROOT")?;
    let mut joints: Vec<MotionJoint> = Vec::new();
    let mut values = 0usize;
    // Iterative descent: a stack of open joints (None: an End Site).
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut pending: Option<(String, Option<usize>)> = Some((t.next("the root's name")?.to_string(), None));
    loop {
        if let Some((name, parent)) = pending.take() {
            let (offset, channels) = joint_header(t)?;
            if joints.iter().any(|j| j.name == name) {
                return Err(t.err(format!("joint `{name}` is named twice")));
            }
            if joints.len() == MAX_JOINTS || stack.len() == MAX_DEPTH {
                return Err(t.err(format!("expected at most {MAX_JOINTS} joints nested at most {MAX_DEPTH} deep")));
            }
            let count = channels.len();
            joints.push(MotionJoint { name, parent, offset, channels, first_value: values });
            values += count;
            stack.push(Some(joints.len() - 1));
        }
        let Some(&top) = stack.last() else { break };
        let word = t.next("`JOINT`, `End Site` or `}`")?;
        match word.to_ascii_uppercase().as_str() {
            "JOINT" => {
                let Some(parent) = top else { return Err(t.err("an End Site has no joints")) };
                pending = Some((t.next("a joint name")?.to_string(), Some(parent)));
            }
            "END" => {
                t.expect("Site")?;
                t.expect("{")?;
                t.expect("OFFSET")?;
                for a in ["x", "y", "z"] {
                    t.number(&format!("an End Site offset {a}"))?;
                }
                stack.push(None);
            }
            "}" => {
                stack.pop();
            }
            _ => {
                t.at -= 1;
                return Err(t.err(format!("expected `JOINT`, `End Site` or `}}`, got `{word}`")));
            }
        }
    }
    Ok(joints)
}

/// The MOTION section of `values` channel values a frame: the frame time
/// (s) and every frame's values.
fn frames(t: &mut Tokens<'_>, values: usize) -> Result<(f64, Vec<Vec<f64>>), ParseError> {
    t.expect("MOTION")?;
    t.expect("Frames:")?;
    let frames = t.number("a frame count")?;
    if !(frames >= 1.0 && frames.fract() == 0.0 && frames * values.max(1) as f64 <= MAX_VALUES as f64) {
        t.at -= 1;
        return Err(t.err(format!("expected a frame count of at least 1 (at most {MAX_VALUES} values in all), got {frames}")));
    }
    t.expect("Frame")?;
    t.expect("Time:")?;
    let frame_time = t.number("a frame time in seconds")?;
    if frame_time <= 0.0 {
        t.at -= 1;
        return Err(t.err(format!("expected a frame time > 0 s, got {frame_time}")));
    }
    let mut rows = Vec::with_capacity(frames as usize);
    for f in 0..frames as usize {
        let mut row = Vec::with_capacity(values);
        for _ in 0..values {
            row.push(t.number(&format!("frame {f}'s channel values ({values} a frame)"))?);
        }
        rows.push(row);
    }
    Ok((frame_time, rows))
}

/// Parses a BVH file's text. Any text gives a motion or an error naming the
/// line and what was expected, never a panic (fuzzed).
pub fn parse(text: &str) -> Result<Motion, ParseError> {
    let mut t = Tokens::new(text);
    let joints = hierarchy(&mut t)?;
    let values = joints.iter().map(|j| j.channels.len()).sum();
    let (frame_time, rows) = frames(&mut t, values)?;
    if let Some(extra) = t.peek() {
        return Err(t.err(format!("expected the end of the file after {} frames, got `{extra}`", rows.len())));
    }
    Ok(Motion { joints, frame_time, frames: rows })
}

impl Motion {
    /// Each joint's pose in frame `f` (not interpolated).
    pub fn frame(&self, f: usize) -> Vec<JointSample> {
        let row = &self.frames[f];
        self.joints
            .iter()
            .map(|j| {
                let mut rotation = DQuat::IDENTITY;
                let mut position = None::<DVec3>;
                for (k, c) in j.channels.iter().enumerate() {
                    let v = row[j.first_value + k];
                    let r = v.to_radians();
                    match c {
                        Channel::Xrotation => rotation *= DQuat::from_rotation_x(r),
                        Channel::Yrotation => rotation *= DQuat::from_rotation_y(r),
                        Channel::Zrotation => rotation *= DQuat::from_rotation_z(r),
                        Channel::Xposition => position.get_or_insert(j.offset).x = v,
                        Channel::Yposition => position.get_or_insert(j.offset).y = v,
                        Channel::Zposition => position.get_or_insert(j.offset).z = v,
                    }
                }
                JointSample { rotation, position }
            })
            .collect()
    }

    /// Why looping this clip would jerk, if it would: a cycle's last frame
    /// leads into its first as one frame leads into the next, so the step
    /// from the last frame to the first may be at most 3 times the joint's
    /// largest step between consecutive frames (plus 0.5 degree, or 1 mm
    /// of the file's units in metres, for a still joint). Names the joint
    /// with the largest such jump.
    pub fn cycle_break(&self) -> Option<String> {
        let n = self.frames.len();
        if n < 2 {
            return None;
        }
        let frames: Vec<Vec<JointSample>> = (0..n).map(|f| self.frame(f)).collect();
        let turn = |a: &JointSample, b: &JointSample| a.rotation.angle_between(b.rotation).to_degrees();
        let shift = |a: &JointSample, b: &JointSample| match (a.position, b.position) {
            (Some(p), Some(q)) => p.distance(q),
            _ => 0.0,
        };
        let mut worst: Option<(f64, String)> = None;
        for (j, joint) in self.joints.iter().enumerate() {
            for (what, measure, slack, unit) in [("turns", &turn as &dyn Fn(&JointSample, &JointSample) -> f64, 0.5, "deg"), ("moves", &shift, 1e-3, "units")] {
                let step = (1..n).map(|f| measure(&frames[f - 1][j], &frames[f][j])).fold(0.0, f64::max);
                let wrap = measure(&frames[n - 1][j], &frames[0][j]);
                let excess = wrap - (3.0 * step + slack);
                if excess > 0.0 && worst.as_ref().is_none_or(|(e, _)| excess > *e) {
                    let message = format!(
                        "joint `{}` {what} {wrap:.3} {unit} from the last frame to the first, against at most {step:.3} {unit} between consecutive frames",
                        joint.name
                    );
                    worst = Some((excess, message));
                }
            }
        }
        worst.map(|(_, m)| m)
    }

    /// The frame shown at time `t` (s) of playback: `start_frame + t ·
    /// speed / frame_time`; `looped` wraps past the last frame to the first
    /// (a cycle), else the last frame holds.
    pub fn playhead(&self, t: f64, speed: f64, start_frame: f64, looped: bool) -> f64 {
        let n = self.frames.len();
        let f = start_frame + t * speed / self.frame_time;
        if looped {
            f.rem_euclid(n as f64)
        } else {
            f.clamp(0.0, (n - 1) as f64)
        }
    }

    /// Each joint's pose at time `t` (s) of playback (`playhead`), between
    /// frames interpolated (slerp, lerp).
    pub fn sample(&self, t: f64, speed: f64, start_frame: f64, looped: bool) -> Vec<JointSample> {
        self.sample_frame(self.playhead(t, speed, start_frame, looped), looped)
    }

    /// Each joint's pose at (fractional) frame `f` of the clip; `looped`
    /// interpolates past the last frame towards the first.
    pub fn sample_frame(&self, f: f64, looped: bool) -> Vec<JointSample> {
        let n = self.frames.len();
        let i = (f.floor() as usize).min(n - 1);
        let w = f - i as f64;
        let j = if looped { (i + 1) % n } else { (i + 1).min(n - 1) };
        let (a, b) = (self.frame(i), self.frame(j));
        if w == 0.0 || i == j {
            return a;
        }
        a.iter()
            .zip(&b)
            .map(|(a, b)| JointSample {
                rotation: a.rotation.slerp(b.rotation, w),
                position: match (a.position, b.position) {
                    (Some(p), Some(q)) => Some(p.lerp(q, w)),
                    (p, _) => p,
                },
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_JOINTS: &str = "HIERARCHY
ROOT hips
{
  OFFSET 0.0 1.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT knee
  {
    OFFSET 0.1 -0.5 0.02
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 -0.5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0.0 1.0 0.0  90 0 0   0 0 0
0.0 1.2 0.4  0 0 0   30 0 90
";

    #[test]
    fn offsets_channels_and_values_are_the_files_own() {
        let m = parse(TWO_JOINTS).unwrap();
        assert_eq!(m.joints.len(), 2);
        assert_eq!(m.joints[1].name, "knee");
        assert_eq!(m.joints[1].parent, Some(0));
        assert_eq!(m.joints[1].offset, DVec3::new(0.1, -0.5, 0.02));
        assert_eq!(m.joints[0].channels[3], Channel::Zrotation);
        assert_eq!(m.joints[1].first_value, 6);
        assert_eq!(m.frame_time, 0.04);
        assert_eq!(m.frames[1], vec![0.0, 1.2, 0.4, 0.0, 0.0, 0.0, 30.0, 0.0, 90.0]);
    }

    #[test]
    fn rotation_channels_compose_in_the_order_listed() {
        let m = parse(TWO_JOINTS).unwrap();
        // Frame 1, knee: X 30 then Z 90 => Rx(30)·Rz(90): +x -> Rz: +y -> Rx(30): (0, cos30, sin30).
        let knee = m.frame(1)[1].rotation;
        let expected = DVec3::new(0.0, 30f64.to_radians().cos(), 30f64.to_radians().sin());
        assert!((knee * DVec3::X - expected).length() < 1e-12, "{}", knee * DVec3::X);
        // Frame 0, hips: Zrotation 90 first.
        assert!((m.frame(0)[0].rotation * DVec3::X - DVec3::Y).length() < 1e-12);
        assert_eq!(m.frame(1)[0].position, Some(DVec3::new(0.0, 1.2, 0.4)));
        assert_eq!(m.frame(1)[1].position, None);
    }

    #[test]
    fn sampling_interpolates_loops_and_holds() {
        let m = parse(TWO_JOINTS).unwrap();
        // Half way between the frames: root y 1.1.
        let mid = m.sample(0.02, 1.0, 0.0, false);
        assert!((mid[0].position.unwrap().y - 1.1).abs() < 1e-12);
        // Twice the speed reaches frame 1 at 0.02 s.
        assert!((m.sample(0.02, 2.0, 0.0, false)[0].position.unwrap().y - 1.2).abs() < 1e-12);
        // Held at the end without a loop; looped, 0.08 s is frame 0 again.
        assert!((m.sample(10.0, 1.0, 0.0, false)[0].position.unwrap().y - 1.2).abs() < 1e-12);
        assert!((m.sample(0.08, 1.0, 0.0, true)[0].position.unwrap().y - 1.0).abs() < 1e-12);
        // Start frame 1: t = 0 is frame 1.
        assert!((m.sample(0.0, 1.0, 1.0, false)[0].position.unwrap().z - 0.4).abs() < 1e-12);
    }

    #[test]
    fn bad_files_name_the_line_and_what_was_expected() {
        let cases = [
            ("", "end of file", "HIERARCHY"),
            ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 x\n", "line 4", "offset z"),
            ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Wrotation\n}", "line 5", "channel"),
            (&TWO_JOINTS.replace("Frames: 2", "Frames: 3"), "end of file", "frame 2"),
            (&TWO_JOINTS.replace("Frame Time: 0.04", "Frame Time: -1"), "line 18", "frame time"),
            (&TWO_JOINTS.replace("JOINT knee", "JOINT hips"), "line", "named twice"),
            (&format!("{TWO_JOINTS} 7"), "line 21", "end of the file"),
        ];
        for (text, line, what) in cases {
            let e = parse(text).unwrap_err();
            assert!(e.line.starts_with(line) && e.message.contains(what), "{text:?}: {e}");
        }
    }

    #[test]
    fn a_clip_is_a_cycle_only_if_its_last_frame_leads_into_its_first() {
        // The hips turning about z through the given angles, one a frame.
        let turning = |angles: &[i32]| {
            let text = TWO_JOINTS.replace("Frames: 2", &format!("Frames: {}", angles.len()));
            let (head, _) = text.split_at(text.find("Frame Time").unwrap());
            let rows: String = angles.iter().map(|a| format!("0 1 0 {a} 0 0 0 0 0\n")).collect();
            parse(&format!("{head}Frame Time: 0.04\n{rows}")).unwrap()
        };
        // Out and back: the last frame is one step of 5 degrees from the first.
        assert_eq!(turning(&[0, 5, 10, 15, 20, 15, 10, 5]).cycle_break(), None);
        // Out only: looping would jump 40 degrees at once.
        let e = turning(&[0, 5, 10, 15, 20, 25, 30, 35, 40]).cycle_break().expect("a jump");
        assert!(e.contains("`hips`") && e.contains("40.000 deg") && e.contains("5.000 deg"), "{e}");
    }

    #[test]
    fn deep_nesting_is_refused_not_overflowed() {
        let mut s = String::from("HIERARCHY\nROOT j0\n{ OFFSET 0 0 0 CHANNELS 0\n");
        for i in 1..200 {
            s += &format!("JOINT j{i} {{ OFFSET 0 0 0 CHANNELS 0\n");
        }
        let e = parse(&s).unwrap_err();
        assert!(e.message.contains("nested"), "{e}");
    }
}
