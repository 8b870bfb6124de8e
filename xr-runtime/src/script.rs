//! The pose script the test runtime serves: VIEW poses in STAGE space over time, with their
//! location flags, plus optional events (a runtime loss) and the LOCAL space's origin.
//!
//! Two formats, chosen by the first non-blank character:
//! - JSON (`{`): `{"xr_time_base_ns": 1000000000, "lose_runtime_at_s": 2.5,
//!   "local_in_stage": {"position": [x,y,z], "orientation_xyzw": [x,y,z,w]},
//!   "samples": [{"t_s": 0.0, "position": [x,y,z], "orientation_xyzw": [x,y,z,w], "flags": 15}]}`
//!   "controllers": {"left": [{"t_s": 0.0, "position": [x,y,z], "orientation_xyzw": [x,y,z,w],
//!   "flags": 15, "active": true}], "right": [...]}}`
//!   (every field but `samples` optional; a hand with no controller samples has no controller,
//!   so its actions are never active; `active: false` is a controller switched off, `flags: 0`
//!   one that is on but untracked);
//! - CSV: one sample per line, `t_s,px,py,pz,qx,qy,qz,qw,flags`; blank lines, `#` comments and
//!   a header line starting with `t_s` are skipped.
//!
//! A sample holds from its time until the next sample's (sample-and-hold, so a located pose
//! equals one script row exactly); before the first sample the first one is served, after the
//! last the last one. Times are seconds after the instance's time origin, rounded to whole ns.

use serde::Deserialize;

/// `XrSpaceLocationFlags` with all four bits set (orientation/position valid and tracked).
pub const FLAGS_ALL: u64 = 0xF;

/// The `XrTime` of the script's zero unless the script says otherwise (1 s, so times are > 0).
pub const DEFAULT_XR_TIME_BASE_NS: i64 = 1_000_000_000;

/// A rigid pose: position (m) and unit quaternion x y z w.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct ScriptPose {
    /// Position, metres.
    pub position: [f32; 3],
    /// Orientation quaternion x y z w.
    pub orientation_xyzw: [f32; 4],
}

impl ScriptPose {
    /// The identity pose.
    pub const IDENTITY: ScriptPose =
        ScriptPose { position: [0.0; 3], orientation_xyzw: [0.0, 0.0, 0.0, 1.0] };
}

/// One scripted VIEW pose in STAGE space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptSample {
    /// Time after the script's zero, ns.
    pub t_ns: i64,
    /// The pose.
    pub pose: ScriptPose,
    /// `XrSpaceLocationFlags` bits served with it.
    pub flags: u64,
}

/// One scripted controller grip pose in STAGE space (held like head samples).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerSample {
    /// Time after the script's zero, ns.
    pub t_ns: i64,
    /// The grip pose.
    pub pose: ScriptPose,
    /// `XrSpaceLocationFlags` bits served with it while active.
    pub flags: u64,
    /// Whether the controller is on: its pose actions are active at a sync in this sample.
    pub active: bool,
}

/// A parsed, checked script.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    /// `XrTime` of the script's zero, ns.
    pub xr_time_base_ns: i64,
    /// When (script time, ns) the runtime reports its instance as lost; once per process.
    pub lose_runtime_at_ns: Option<i64>,
    /// Pose of the LOCAL reference space in STAGE space.
    pub local_in_stage: ScriptPose,
    /// Samples in time order (at least one).
    pub samples: Vec<ScriptSample>,
    /// Controller samples in time order, left then right (empty: no controller in that hand).
    pub controllers: [Vec<ControllerSample>; 2],
}

/// Why a script was refused (names the file or line and field).
#[derive(Debug, Clone, PartialEq)]
pub struct ScriptError(pub String);

impl std::fmt::Display for ScriptError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScriptError {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonScript {
    xr_time_base_ns: Option<i64>,
    lose_runtime_at_s: Option<f64>,
    local_in_stage: Option<ScriptPose>,
    samples: Vec<JsonSample>,
    #[serde(default)]
    controllers: JsonControllers,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct JsonControllers {
    #[serde(default)]
    left: Vec<JsonController>,
    #[serde(default)]
    right: Vec<JsonController>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonController {
    t_s: f64,
    position: [f32; 3],
    orientation_xyzw: [f32; 4],
    #[serde(default = "all_flags")]
    flags: u64,
    #[serde(default = "yes")]
    active: bool,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonSample {
    t_s: f64,
    position: [f32; 3],
    orientation_xyzw: [f32; 4],
    #[serde(default = "all_flags")]
    flags: u64,
}

fn all_flags() -> u64 {
    FLAGS_ALL
}

/// Seconds to whole nanoseconds, refusing non-finite or out-of-range values.
pub fn seconds_to_ns(t_s: f64) -> Option<i64> {
    let ns = (t_s * 1e9).round();
    (ns.is_finite() && ns.abs() < 9.0e18).then_some(ns as i64)
}

impl Script {
    /// A script of one still pose 1.6 m above the stage origin, fully tracked (the default
    /// when `LINGO_XR_SCRIPT` is unset).
    pub fn still() -> Script {
        Script {
            xr_time_base_ns: DEFAULT_XR_TIME_BASE_NS,
            lose_runtime_at_ns: None,
            local_in_stage: ScriptPose::IDENTITY,
            samples: vec![ScriptSample {
                t_ns: 0,
                pose: ScriptPose {
                    position: [0.0, 1.6, 0.0],
                    orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                },
                flags: FLAGS_ALL,
            }],
            controllers: [Vec::new(), Vec::new()],
        }
    }

    /// Parses a script from its text; `origin` (a file name) goes into error messages.
    pub fn parse(text: &str, origin: &str) -> Result<Script, ScriptError> {
        let script = if text.trim_start().starts_with('{') {
            Self::parse_json(text, origin)?
        } else {
            Self::parse_csv(text, origin)?
        };
        script.check(origin)?;
        Ok(script)
    }

    fn parse_json(text: &str, origin: &str) -> Result<Script, ScriptError> {
        let raw: JsonScript = serde_json::from_str(text)
            .map_err(|e| ScriptError(format!("{origin}: not a pose script: {e}")))?;
        let lose_runtime_at_ns = match raw.lose_runtime_at_s {
            None => None,
            Some(t) => Some(seconds_to_ns(t).ok_or_else(|| {
                ScriptError(format!("{origin}: lose_runtime_at_s {t} is not a finite time"))
            })?),
        };
        let mut samples = Vec::with_capacity(raw.samples.len());
        for (i, s) in raw.samples.iter().enumerate() {
            let t_ns = seconds_to_ns(s.t_s).ok_or_else(|| {
                ScriptError(format!("{origin}: samples[{i}].t_s {} is not a finite time", s.t_s))
            })?;
            samples.push(ScriptSample {
                t_ns,
                pose: ScriptPose { position: s.position, orientation_xyzw: s.orientation_xyzw },
                flags: s.flags,
            });
        }
        let hand = |name: &str, rows: &[JsonController]| -> Result<_, ScriptError> {
            let mut out = Vec::with_capacity(rows.len());
            for (i, c) in rows.iter().enumerate() {
                let t_ns = seconds_to_ns(c.t_s).ok_or_else(|| {
                    ScriptError(format!(
                        "{origin}: controllers.{name}[{i}].t_s {} is not a finite time",
                        c.t_s
                    ))
                })?;
                let pose =
                    ScriptPose { position: c.position, orientation_xyzw: c.orientation_xyzw };
                out.push(ControllerSample { t_ns, pose, flags: c.flags, active: c.active });
            }
            Ok(out)
        };
        Ok(Script {
            xr_time_base_ns: raw.xr_time_base_ns.unwrap_or(DEFAULT_XR_TIME_BASE_NS),
            lose_runtime_at_ns,
            local_in_stage: raw.local_in_stage.unwrap_or(ScriptPose::IDENTITY),
            samples,
            controllers: [
                hand("left", &raw.controllers.left)?,
                hand("right", &raw.controllers.right)?,
            ],
        })
    }

    fn parse_csv(text: &str, origin: &str) -> Result<Script, ScriptError> {
        let mut samples = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') || line.starts_with("t_s") {
                continue;
            }
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let at = |what: &str| format!("{origin}:{}: {what}", n + 1);
            if fields.len() != 9 {
                return Err(ScriptError(at(&format!(
                    "expected 9 fields t_s,px,py,pz,qx,qy,qz,qw,flags, found {}",
                    fields.len()
                ))));
            }
            let num = |i: usize, name: &str| -> Result<f64, ScriptError> {
                fields[i].parse::<f64>().map_err(|_| {
                    ScriptError(at(&format!("{name} '{}' is not a number", fields[i])))
                })
            };
            let t_s = num(0, "t_s")?;
            let t_ns = seconds_to_ns(t_s)
                .ok_or_else(|| ScriptError(at(&format!("t_s {t_s} is not a finite time"))))?;
            let mut v = [0f32; 7];
            for (k, name) in ["px", "py", "pz", "qx", "qy", "qz", "qw"].iter().enumerate() {
                v[k] = num(k + 1, name)? as f32;
            }
            let flags = parse_flags(fields[8]).ok_or_else(|| {
                ScriptError(at(&format!("flags '{}' is not an integer", fields[8])))
            })?;
            samples.push(ScriptSample {
                t_ns,
                pose: ScriptPose {
                    position: [v[0], v[1], v[2]],
                    orientation_xyzw: [v[3], v[4], v[5], v[6]],
                },
                flags,
            });
        }
        Ok(Script {
            xr_time_base_ns: DEFAULT_XR_TIME_BASE_NS,
            lose_runtime_at_ns: None,
            local_in_stage: ScriptPose::IDENTITY,
            samples,
            controllers: [Vec::new(), Vec::new()],
        })
    }

    fn check(&self, origin: &str) -> Result<(), ScriptError> {
        if self.samples.is_empty() {
            return Err(ScriptError(format!("{origin}: the script has no samples")));
        }
        if self.xr_time_base_ns <= 0 {
            return Err(ScriptError(format!(
                "{origin}: xr_time_base_ns must be > 0 (XrTime is positive), got {}",
                self.xr_time_base_ns
            )));
        }
        let pose_ok = |p: &ScriptPose| {
            let n2: f32 = p.orientation_xyzw.iter().map(|c| c * c).sum();
            p.position.iter().chain(p.orientation_xyzw.iter()).all(|c| c.is_finite())
                && (n2 - 1.0).abs() < 1e-3
        };
        if !pose_ok(&self.local_in_stage) {
            return Err(ScriptError(format!(
                "{origin}: local_in_stage needs a finite position and a unit quaternion"
            )));
        }
        for (i, s) in self.samples.iter().enumerate() {
            if !pose_ok(&s.pose) {
                return Err(ScriptError(format!(
                    "{origin}: sample {i} needs a finite position and a unit quaternion \
                     (|q| within 1e-3 of 1)"
                )));
            }
            if s.flags & !FLAGS_ALL != 0 {
                return Err(ScriptError(format!(
                    "{origin}: sample {i} flags {:#x} has bits beyond the four location bits",
                    s.flags
                )));
            }
            if i > 0 && s.t_ns <= self.samples[i - 1].t_ns {
                return Err(ScriptError(format!(
                    "{origin}: sample {i} time is not after sample {}'s",
                    i - 1
                )));
            }
        }
        for (name, rows) in ["left", "right"].iter().zip(&self.controllers) {
            for (i, c) in rows.iter().enumerate() {
                let at = format!("{origin}: controllers.{name}[{i}]");
                if !pose_ok(&c.pose) {
                    return Err(ScriptError(format!(
                        "{at} needs a finite position and a unit quaternion"
                    )));
                }
                if c.flags & !FLAGS_ALL != 0 {
                    return Err(ScriptError(format!("{at} flags {:#x} beyond bit 3", c.flags)));
                }
                if i > 0 && c.t_ns <= rows[i - 1].t_ns {
                    return Err(ScriptError(format!("{at} time is not after the previous one")));
                }
            }
        }
        Ok(())
    }

    /// The sample that holds at script time `t_ns` (see the module docs).
    pub fn sample_at(&self, t_ns: i64) -> &ScriptSample {
        let after = self.samples.partition_point(|s| s.t_ns <= t_ns);
        &self.samples[after.saturating_sub(1).min(self.samples.len() - 1)]
    }
}

impl Script {
    /// The controller sample that holds at script time `t_ns` in `hand` (0 left, 1 right),
    /// `None` when the script has no controller there.
    pub fn controller_at(&self, hand: usize, t_ns: i64) -> Option<&ControllerSample> {
        let rows = self.controllers.get(hand)?;
        let after = rows.partition_point(|s| s.t_ns <= t_ns);
        rows.get(after.saturating_sub(1))
    }
}

fn parse_flags(text: &str) -> Option<u64> {
    match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u64::from_str_radix(hex, 16).ok(),
        None => text.parse().ok(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_and_json_give_the_same_script() {
        let csv =
            "t_s,px,py,pz,qx,qy,qz,qw,flags\n0,0,1.5,0,0,0,0,1,15\n0.5,0.25,1.5,0,0,0,0,1,0x3\n";
        let json = r#"{"samples":[{"t_s":0,"position":[0,1.5,0],"orientation_xyzw":[0,0,0,1]},
            {"t_s":0.5,"position":[0.25,1.5,0],"orientation_xyzw":[0,0,0,1],"flags":3}]}"#;
        let a = Script::parse(csv, "a.csv").expect("csv");
        let b = Script::parse(json, "b.json").expect("json");
        assert_eq!(a, b);
        assert_eq!(a.sample_at(-5).t_ns, 0);
        assert_eq!(a.sample_at(499_999_999).flags, 15);
        assert_eq!(a.sample_at(500_000_000).flags, 3);
        assert_eq!(a.sample_at(i64::MAX).flags, 3);
    }

    #[test]
    fn controllers_hold_per_hand_and_a_hand_without_samples_has_none() {
        let json = r#"{"samples":[{"t_s":0,"position":[0,1.5,0],"orientation_xyzw":[0,0,0,1]}],
            "controllers":{"left":[
              {"t_s":0,"position":[-0.2,1,0],"orientation_xyzw":[0,0,0,1]},
              {"t_s":1,"position":[-0.3,1,0],"orientation_xyzw":[0,0,0,1],"flags":0},
              {"t_s":2,"position":[-0.4,1,0],"orientation_xyzw":[0,0,0,1],"active":false}]}}"#;
        let s = Script::parse(json, "c.json").expect("script");
        assert_eq!(s.controller_at(0, -1).map(|c| c.flags), Some(FLAGS_ALL));
        assert_eq!(s.controller_at(0, 1_500_000_000).map(|c| c.flags), Some(0));
        let off = s.controller_at(0, 9_000_000_000).expect("held after the last");
        assert!(!off.active && off.pose.position[0] == -0.4);
        assert!(s.controller_at(1, 0).is_none() && s.controller_at(2, 0).is_none());
        let bad = json.replace("\"t_s\":2", "\"t_s\":0.5");
        let e = Script::parse(&bad, "c.json").expect_err("order");
        assert!(e.0.contains("controllers.left[2]"), "{e}");
    }

    #[test]
    fn bad_scripts_name_the_line_or_field() {
        let e = Script::parse("0,0,0,0,0,0,0,1\n", "s.csv").expect_err("8 fields");
        assert!(e.0.contains("s.csv:1") && e.0.contains("9 fields"), "{e}");
        let e = Script::parse("0,0,0,0,0,0,0,2,15\n", "s.csv").expect_err("non-unit q");
        assert!(e.0.contains("unit quaternion"), "{e}");
        let e =
            Script::parse("1,0,0,0,0,0,0,1,15\n0,0,0,0,0,0,0,1,15\n", "s.csv").expect_err("order");
        assert!(e.0.contains("not after"), "{e}");
        let e = Script::parse("{\"samples\":[]}", "s.json").expect_err("empty");
        assert!(e.0.contains("no samples"), "{e}");
        let e = Script::parse("{\"sample\":[]}", "s.json").expect_err("typo");
        assert!(e.0.contains("s.json"), "{e}");
    }
}
