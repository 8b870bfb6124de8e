//! Biovision hierarchy (BVH) motion files: the HIERARCHY (joint tree, offsets, channels) and
//! the MOTION block (frames of channel values), with forward kinematics to world positions.
//!
//! Made for the CMU cgspeed conversion that Debian ships in `assimp-testmodels`
//! ([`CMU_BVH_DIR`]): Y up, the subject faces +Z with its left at +X in the rest pose,
//! rotations in degrees, 120 frames per second. Lengths are in the CMU ASF unit
//! ([`CMU_UNIT_M`]); retargeting rescales by leg length, so the unit only matters for
//! reporting. Errors name the file, the line and the field that was expected.

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};

/// Where Debian's `assimp-testmodels` package installs the CMU BVH clips (01_01.bvh, 01_03.bvh).
pub const CMU_BVH_DIR: &str = "/usr/share/assimp/models/BVH";

/// Metres per CMU ASF length unit (`:units length 0.45`: 1 unit = 1/0.45 inch); the legs of
/// subject 01 measure about 14.5 units = 0.82 m with it.
pub const CMU_UNIT_M: f64 = 0.0254 / 0.45;

/// What can go wrong reading or retargeting a BVH file; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum BvhError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The text does not follow the BVH grammar.
    #[error("{file}:{line}: expected {expected}, found `{found}`")]
    Syntax {
        /// The file (or in-memory name).
        file: String,
        /// 1-based line number of the offending token (0 at end of file).
        line: usize,
        /// What the grammar wanted there (names the field, e.g. `OFFSET z of joint LeftLeg`).
        expected: String,
        /// The token found (`end of file` when the text ran out).
        found: String,
    },
    /// The file is well formed but cannot be retargeted (a joint the map needs is missing,
    /// no frames, a degenerate bone).
    #[error("{file}: cannot retarget: {reason}")]
    Retarget {
        /// The file.
        file: String,
        /// What is wrong, naming the joint or frame.
        reason: String,
    },
    /// The body model rejected a query made while retargeting.
    #[error("{file}: body model: {source}")]
    Body {
        /// The file being retargeted.
        file: String,
        /// The body error.
        #[source]
        source: Box<crate::BodyError>,
    },
}

/// One degree of freedom of a BVH joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Translation along X (length units).
    Xposition,
    /// Translation along Y.
    Yposition,
    /// Translation along Z.
    Zposition,
    /// Rotation about X (degrees).
    Xrotation,
    /// Rotation about Y (degrees).
    Yrotation,
    /// Rotation about Z (degrees).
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

/// One joint of the hierarchy. Parents precede children in [`Bvh::joints`].
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// Joint name as written after ROOT/JOINT.
    pub name: String,
    /// Index of the parent joint; `None` for the root.
    pub parent: Option<usize>,
    /// Offset from the parent joint in the parent's frame (file units).
    pub offset: [f64; 3],
    /// The joint's channels, in file order (rotations compose in this order).
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel within a frame's values.
    pub first_channel: usize,
    /// Offset of the `End Site` below this joint, if it has one.
    pub end_site: Option<[f64; 3]>,
}

/// A parsed BVH file: the joint tree and its frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// File (or in-memory) name, used in errors.
    pub name: String,
    /// Joints, parents before children.
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame (`Frame Time`).
    pub frame_time: f64,
    /// One vector of channel values per frame, each `num_channels()` long.
    pub frames: Vec<Vec<f64>>,
}

/// World-space result of forward kinematics for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhPose {
    /// World position of each joint (file units).
    pub positions: Vec<[f64; 3]>,
    /// World rotation of each joint.
    pub rotations: Vec<Matrix3<f64>>,
    /// World position of each joint's End Site (`None` where it has none).
    pub end_sites: Vec<Option<[f64; 3]>>,
}

/// Tokens with their 1-based line numbers.
struct Tokens<'a> {
    file: &'a str,
    items: Vec<(usize, &'a str)>,
    pos: usize,
}

impl<'a> Tokens<'a> {
    fn new(file: &'a str, text: &'a str) -> Self {
        let items = text
            .lines()
            .enumerate()
            .flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t)))
            .collect();
        Self { file, items, pos: 0 }
    }

    fn err(&self, expected: impl Into<String>) -> BvhError {
        let (line, found) = match self.items.get(self.pos) {
            Some(&(l, t)) => (l, t.to_string()),
            None => (self.items.last().map_or(0, |x| x.0), "end of file".to_string()),
        };
        BvhError::Syntax { file: self.file.to_string(), line, expected: expected.into(), found }
    }

    fn peek(&self) -> Option<&'a str> {
        self.items.get(self.pos).map(|x| x.1)
    }

    fn next(&mut self, expected: &str) -> Result<&'a str, BvhError> {
        match self.items.get(self.pos) {
            Some(&(_, t)) => {
                self.pos += 1;
                Ok(t)
            }
            None => Err(self.err(expected)),
        }
    }

    fn keyword(&mut self, word: &str) -> Result<(), BvhError> {
        match self.peek() {
            Some(t) if t.eq_ignore_ascii_case(word) => {
                self.pos += 1;
                Ok(())
            }
            _ => Err(self.err(format!("`{word}`"))),
        }
    }

    fn number(&mut self, field: &str) -> Result<f64, BvhError> {
        match self.peek().map(|t| (t, t.parse::<f64>())) {
            Some((_, Ok(v))) if v.is_finite() => {
                self.pos += 1;
                Ok(v)
            }
            _ => Err(self.err(format!("a finite number for {field}"))),
        }
    }

    fn count(&mut self, field: &str) -> Result<usize, BvhError> {
        match self.peek().map(|t| t.parse::<usize>()) {
            Some(Ok(v)) => {
                self.pos += 1;
                Ok(v)
            }
            _ => Err(self.err(format!("a non-negative integer for {field}"))),
        }
    }
}

impl Bvh {
    /// Reads and parses a BVH file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, BvhError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| BvhError::Io { file: file.clone(), source })?;
        Self::parse(&text, &file)
    }

    /// Parses BVH text; `name` identifies it in errors.
    pub fn parse(text: &str, name: &str) -> Result<Self, BvhError> {
        let mut tk = Tokens::new(name, text);
        tk.keyword("HIERARCHY")?;
        tk.keyword("ROOT")?;
        let mut joints = Vec::new();
        let mut channels = 0usize;
        parse_joint(&mut tk, None, 0, &mut joints, &mut channels)?;
        tk.keyword("MOTION")?;
        tk.keyword("Frames:")?;
        let n = tk.count("the frame count after `Frames:`")?;
        tk.keyword("Frame")?;
        tk.keyword("Time:")?;
        let frame_time = tk.number("`Frame Time:`")?;
        if frame_time <= 0.0 {
            tk.pos -= 1;
            return Err(tk.err("a positive `Frame Time:`"));
        }
        let mut frames = Vec::with_capacity(n.min(1 << 20));
        for f in 0..n {
            let mut values = Vec::with_capacity(channels);
            for c in 0..channels {
                values.push(tk.number(&format!("channel {c} of frame {f}"))?);
            }
            frames.push(values);
        }
        // Some exporters write more frames than `Frames:` declares (Boxing_Toes.bvh has one
        // extra); whole extra frames are ignored, anything else after the data is an error.
        let rest = tk.items.len() - tk.pos;
        if rest > 0 && (channels == 0 || !rest.is_multiple_of(channels)) {
            return Err(tk.err(format!("end of file after {n} frames of {channels} channels")));
        }
        while tk.peek().is_some() {
            tk.number("a value of a frame beyond the declared count")?;
        }
        Ok(Self { name: name.to_string(), joints, frame_time, frames })
    }

    /// Total number of channels in one frame.
    pub fn num_channels(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Frames per second (`1 / Frame Time`).
    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    /// Forward kinematics of one frame: world positions and rotations of every joint.
    /// Returns `None` when the frame index is out of range.
    pub fn pose(&self, frame: usize) -> Option<BvhPose> {
        let values = self.frames.get(frame)?;
        let n = self.joints.len();
        let mut positions = Vec::with_capacity(n);
        let mut rotations: Vec<Matrix3<f64>> = Vec::with_capacity(n);
        let mut end_sites = Vec::with_capacity(n);
        for j in &self.joints {
            let mut local_t = Vector3::from(j.offset);
            let mut local_r = Matrix3::identity();
            for (k, ch) in j.channels.iter().enumerate() {
                let v = values.get(j.first_channel + k).copied().unwrap_or(0.0);
                match ch {
                    Channel::Xposition => local_t.x += v,
                    Channel::Yposition => local_t.y += v,
                    Channel::Zposition => local_t.z += v,
                    Channel::Xrotation => local_r *= rot(Vector3::x_axis(), v),
                    Channel::Yrotation => local_r *= rot(Vector3::y_axis(), v),
                    Channel::Zrotation => local_r *= rot(Vector3::z_axis(), v),
                }
            }
            let (p, r) = match j.parent {
                // parents precede children, so their entries exist
                Some(pi) => {
                    let pr = rotations[pi];
                    let pp = Vector3::from(positions[pi]);
                    (pp + pr * local_t, pr * local_r)
                }
                None => (local_t, local_r),
            };
            end_sites.push(j.end_site.map(|e| {
                let q = p + r * Vector3::from(e);
                [q.x, q.y, q.z]
            }));
            positions.push([p.x, p.y, p.z]);
            rotations.push(r);
        }
        Some(BvhPose { positions, rotations, end_sites })
    }
}

/// Deepest joint nesting accepted (bounds the parser's recursion on hostile input).
const MAX_DEPTH: usize = 256;

fn rot(axis: nalgebra::Unit<Vector3<f64>>, degrees: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&axis, degrees.to_radians()).into_inner()
}

fn parse_joint(
    tk: &mut Tokens<'_>,
    parent: Option<usize>,
    depth: usize,
    joints: &mut Vec<BvhJoint>,
    channels: &mut usize,
) -> Result<(), BvhError> {
    if depth > MAX_DEPTH {
        return Err(tk.err(format!("a joint tree at most {MAX_DEPTH} levels deep")));
    }
    let name = tk.next("a joint name")?.to_string();
    tk.keyword("{")?;
    tk.keyword("OFFSET")?;
    let mut offset = [0.0; 3];
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        offset[k] = tk.number(&format!("OFFSET {axis} of joint {name}"))?;
    }
    tk.keyword("CHANNELS")?;
    let nc = tk.count(&format!("the CHANNELS count of joint {name}"))?;
    if nc > 6 {
        tk.pos -= 1;
        return Err(tk.err(format!("at most 6 CHANNELS for joint {name}")));
    }
    let mut chans = Vec::with_capacity(nc);
    for _ in 0..nc {
        match tk.peek().and_then(Channel::parse) {
            Some(c) => {
                tk.pos += 1;
                chans.push(c);
            }
            None => {
                return Err(
                    tk.err(format!("a channel name (Xposition..Zrotation) for joint {name}"))
                );
            }
        }
    }
    let index = joints.len();
    joints.push(BvhJoint {
        name: name.clone(),
        parent,
        offset,
        channels: chans,
        first_channel: *channels,
        end_site: None,
    });
    *channels += nc;
    loop {
        match tk.peek() {
            Some(t) if t.eq_ignore_ascii_case("JOINT") => {
                tk.pos += 1;
                parse_joint(tk, Some(index), depth + 1, joints, channels)?;
            }
            Some(t) if t.eq_ignore_ascii_case("End") => {
                tk.pos += 1;
                tk.keyword("Site")?;
                tk.keyword("{")?;
                tk.keyword("OFFSET")?;
                let mut e = [0.0; 3];
                for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                    e[k] = tk.number(&format!("End Site OFFSET {axis} of joint {name}"))?;
                }
                tk.keyword("}")?;
                joints[index].end_site = Some(e);
            }
            Some("}") => {
                tk.pos += 1;
                return Ok(());
            }
            _ => return Err(tk.err(format!("`JOINT`, `End Site` or `}}` in joint {name}"))),
        }
    }
}
