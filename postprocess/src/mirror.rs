//! Left/right mirroring of store rows, to double the data (DESIGN.md §4): the body through
//! the `body` crate's mirroring (joints: negate x, swap left and right; poses: swap left and
//! right chains, axis-angle `(x, y, z) → (x, −y, −z)`; root translation so that the pelvis,
//! not the translation, is mirrored: `M(t + J0) − J0`), objects (negate x, quaternion
//! `(x, y, z, w) → (x, −y, −z, w)`), hands and contact flags swapped, per-marker flags
//! permuted to the mirrored markers, and text with "left" ↔ "right" and "clockwise" ↔
//! "counterclockwise". Every function is an exact involution (twice gives the input back),
//! except the translation of a body whose pelvis rest joint is off x = 0, which comes back
//! up to rounding.

use lingo_body::{mirror_motion_joints, mirror_pose, mirror_trans};
use lingo_schemas::store::POSE_DIM;
use lingo_schemas::{ClipRow, FrameRow, ObjectPose};

/// Suffix of a mirrored clip's id.
pub const MIRROR_SUFFIX: &str = "-m";

/// Word pairs swapped in mirrored text (both directions).
const SWAPS: [(&str, &str); 5] = [
    ("left", "right"),
    ("leftward", "rightward"),
    ("leftwards", "rightwards"),
    ("clockwise", "counterclockwise"),
    ("lefthand", "righthand"),
];

fn swap_word(lower: &str) -> Option<&'static str> {
    SWAPS.iter().find_map(|&(a, b)| {
        if lower == a {
            Some(b)
        } else if lower == b {
            Some(a)
        } else {
            None
        }
    })
}

/// Case patterns that survive a swap exactly: `left`, `Left`, `LEFT`.
fn recase(pattern: &str, word: &str) -> Option<String> {
    let lower = pattern.to_lowercase();
    if pattern == lower {
        return Some(word.to_string());
    }
    if pattern == pattern.to_uppercase() {
        return Some(word.to_uppercase());
    }
    let mut chars = pattern.chars();
    let first = chars.next()?;
    if first.is_uppercase() && chars.as_str() == chars.as_str().to_lowercase() {
        let mut w = word.chars();
        let f = w.next()?;
        return Some(f.to_uppercase().chain(w).collect());
    }
    None
}

/// Mirrors text: swaps the words of [`SWAPS`] (whole words, separators such as spaces, `-`
/// and `_` kept), keeping lower, Capitalised or UPPER case. Words in another case pattern,
/// and words right after `counter-` or `anti-`, are left alone, so that the map stays an
/// involution.
pub fn mirror_text(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 8);
    let mut tokens: Vec<(bool, &str)> = Vec::new();
    let mut start = 0;
    let mut in_word = false;
    for (i, c) in text.char_indices() {
        let w = c.is_alphanumeric();
        if i > start && w != in_word {
            tokens.push((in_word, &text[start..i]));
            start = i;
        }
        in_word = w;
    }
    if start < text.len() {
        tokens.push((in_word, &text[start..]));
    }
    for (k, &(is_word, tok)) in tokens.iter().enumerate() {
        let prefixed = k >= 2
            && tokens[k - 1].1 == "-"
            && matches!(tokens[k - 2].1.to_lowercase().as_str(), "counter" | "anti");
        let swapped = if is_word && !prefixed {
            swap_word(&tok.to_lowercase()).and_then(|w| recase(tok, w))
        } else {
            None
        };
        out.push_str(swapped.as_deref().unwrap_or(tok));
    }
    out
}

/// The mirror permutation of a marker layout by name: `L…` ↔ `R…` where both exist.
pub fn marker_mirror_map(names: &[String]) -> Vec<usize> {
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let other = match n.chars().next() {
                Some('L') => format!("R{}", &n[1..]),
                Some('R') => format!("L{}", &n[1..]),
                Some('l') => format!("r{}", &n[1..]),
                Some('r') => format!("l{}", &n[1..]),
                _ => String::new(),
            };
            names
                .iter()
                .position(|m| *m == other)
                .or_else(|| inner_side_swap(n).and_then(|o| names.iter().position(|m| *m == o)))
                .unwrap_or(i)
        })
        .collect()
}

/// A name with its side letter inside (Qualisys `HeadL`, `WaistLFront`) with the side
/// swapped: the first upper-case `L`/`R` after the first character that ends the name or
/// starts a capitalised word.
fn inner_side_swap(name: &str) -> Option<String> {
    let b = name.as_bytes();
    (1..b.len()).find_map(|k| {
        let swap = match b[k] {
            b'L' => 'R',
            b'R' => 'L',
            _ => return None,
        };
        let ends_word = k + 1 == b.len() || b[k + 1].is_ascii_uppercase();
        ends_word.then(|| format!("{}{swap}{}", &name[..k], &name[k + 1..]))
    })
}

/// Mirrors an object pose.
pub fn mirror_object(o: &ObjectPose) -> ObjectPose {
    let [x, y, z] = o.translation;
    let [qx, qy, qz, qw] = o.rotation_xyzw;
    ObjectPose {
        object_id: o.object_id.clone(),
        translation: [-x, y, z],
        rotation_xyzw: [qx, -qy, -qz, qw],
    }
}

/// Mirrors one frame. `marker_map` is [`marker_mirror_map`] of the take's layout (flags of
/// a frame whose length differs are kept in place); `rest_pelvis` is the pelvis rest joint
/// `J0` of the frame's body at its betas (`BodyModel::shaped_joints(betas)[0]`), see
/// [`lingo_body::mirror_trans`].
pub fn mirror_frame(f: &FrameRow, marker_map: &[usize], rest_pelvis: [f64; 3]) -> FrameRow {
    let pose64: Vec<f64> = f.poses.iter().map(|&v| f64::from(v)).collect();
    let mut poses = f.poses;
    if let Ok(m) = mirror_pose(&pose64) {
        for (p, v) in poses.iter_mut().zip(m.iter().take(POSE_DIM)) {
            *p = *v as f32;
        }
    }
    let t = mirror_trans(f.trans.map(f64::from), rest_pelvis);
    let joints64: Vec<[f64; 3]> = f.joints.iter().map(|j| j.map(f64::from)).collect();
    let mut joints = f.joints;
    if let Ok(m) = mirror_motion_joints(&joints64) {
        for (j, v) in joints.iter_mut().zip(m) {
            *j = v.map(|x| x as f32);
        }
    }
    let mut flags = f.marker_flags.clone();
    if marker_map.len() == flags.len() {
        for (i, &m) in marker_map.iter().enumerate() {
            flags[m] = f.marker_flags[i];
        }
    }
    let mut residuals = f.marker_residual_m.clone();
    if marker_map.len() == residuals.len() {
        for (i, &m) in marker_map.iter().enumerate() {
            residuals[m] = f.marker_residual_m[i];
        }
    }
    FrameRow {
        scene_id: f.scene_id.clone(),
        take_id: f.take_id.clone(),
        frame_index: f.frame_index,
        time_s: f.time_s,
        poses,
        trans: t.map(|x| x as f32),
        betas: f.betas.clone(),
        joints,
        objects: f.objects.iter().map(mirror_object).collect(),
        contact_left: f.contact_right,
        contact_right: f.contact_left,
        mirrored: !f.mirrored,
        marker_rms_m: f.marker_rms_m,
        marker_flags: flags,
        marker_residual_m: residuals,
    }
}

/// Mirrors one clip: text, variants and motion type through [`mirror_text`], goal x
/// negated, hand swapped, the mirrored flag flipped. An original clip `c` becomes
/// `c-m` with `source_clip_id = c`; a mirrored `c-m` becomes `c` again with no source.
pub fn mirror_clip(c: &ClipRow) -> ClipRow {
    let (clip_id, source_clip_id) = if c.mirrored {
        let base = c.clip_id.strip_suffix(MIRROR_SUFFIX).unwrap_or(&c.clip_id).to_string();
        (base, None)
    } else {
        (format!("{}{MIRROR_SUFFIX}", c.clip_id), Some(c.clip_id.clone()))
    };
    ClipRow {
        clip_id,
        scene_id: c.scene_id.clone(),
        take_id: c.take_id.clone(),
        start_frame: c.start_frame,
        end_frame: c.end_frame,
        motion_type: mirror_text(&c.motion_type),
        stage: c.stage,
        text: mirror_text(&c.text),
        text_variants: c.text_variants.iter().map(|t| mirror_text(t)).collect(),
        goal: c.goal.map(|[x, y, z]| [-x, y, z]),
        goal_kind: c.goal_kind,
        object_id: c.object_id.clone(),
        hand: c.hand.map(|h| h.mirrored()),
        hand_contact_frame: c.hand_contact_frame,
        mirrored: !c.mirrored,
        source_clip_id,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marker_map_pairs_prefix_and_inner_side_letters() {
        let names: Vec<String> =
            ["LASI", "RASI", "HeadL", "HeadR", "WaistLFront", "WaistRFront", "HeadTop", "C7"]
                .map(String::from)
                .to_vec();
        assert_eq!(marker_mirror_map(&names), vec![1, 0, 3, 2, 5, 4, 6, 7]);
    }

    #[test]
    fn text_swaps_words_and_is_an_involution() {
        assert_eq!(
            mirror_text("Turn left, then pick up the cup with your right hand"),
            "Turn right, then pick up the cup with your left hand"
        );
        assert_eq!(mirror_text("spin clockwise"), "spin counterclockwise");
        assert_eq!(mirror_text("LEFT-hand Counterclockwise"), "RIGHT-hand Clockwise");
        assert_eq!(mirror_text("turn_left"), "turn_right");
        assert_eq!(mirror_text("leftover cleft"), "leftover cleft");
        for t in [
            "Turn left and walk rightwards",
            "counter-clockwise and anti-clockwise",
            "lEfT stays; Left goes",
            "walk_front_left",
            "",
            "é left à",
        ] {
            assert_eq!(mirror_text(&mirror_text(t)), t, "{t}");
        }
    }

    #[test]
    fn a_frame_of_a_body_with_its_pelvis_off_x0_mirrors_its_pelvis() {
        // The pelvis joint (the first of the 28) of a frame sits at trans + J0.
        let j0 = [0.25, 0.93, -0.04];
        let trans = [0.5f32, 0.02, 1.5];
        let mut joints = [[0.0f32; 3]; lingo_schemas::store::JOINT_COUNT];
        joints[0] = [0, 1, 2].map(|c| (f64::from(trans[c]) + j0[c]) as f32);
        let f = FrameRow {
            scene_id: "s".into(),
            take_id: "t".into(),
            frame_index: 0,
            time_s: 0.0,
            poses: [0.0; POSE_DIM],
            trans,
            betas: vec![],
            joints,
            objects: vec![],
            contact_left: false,
            contact_right: false,
            mirrored: false,
            marker_rms_m: 0.0,
            marker_flags: vec![],
            marker_residual_m: vec![],
        };
        let m = mirror_frame(&f, &[], j0);
        assert_eq!(m.joints[0], [-joints[0][0], joints[0][1], joints[0][2]]);
        // the mirrored pelvis is where the mirrored parameters put it: trans + J0
        for ((t, j), r) in m.trans.iter().zip(m.joints[0]).zip(j0) {
            assert!((f64::from(*t) + r - f64::from(j)).abs() < 1e-6, "{m:?}");
        }
        let back = mirror_frame(&m, &[], j0);
        for (b, t) in back.trans.iter().zip(f.trans) {
            assert!((b - t).abs() < 1e-6, "{back:?}");
        }
    }

    #[test]
    fn marker_map_pairs_left_and_right() {
        let names: Vec<String> =
            ["LFHD", "RFHD", "C7", "LTOE", "RTOE", "Lonely"].map(String::from).to_vec();
        assert_eq!(marker_mirror_map(&names), vec![1, 0, 2, 4, 3, 5]);
    }
}
