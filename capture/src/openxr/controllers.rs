//! The controllers' grip poses: one action set with a grip-pose action for the left and right
//! hand, bindings suggested for the core controller profiles that name the same grip paths,
//! attached to the session, with one action space per hand. Each sample syncs the actions
//! (only while the session is FOCUSED, as the specification allows) and locates both grips
//! at the head's time, so a row's head and controllers share one `XrTime`. A controller whose
//! action is inactive, or which the runtime located with no valid bit, is absent.

use lingo_schemas::{ControllerPose, LocationFlags};
use openxr as xr;

/// The hands' top-level user paths, left then right.
pub(super) const HANDS: [&str; 2] = ["/user/hand/left", "/user/hand/right"];

/// Controller profiles of OpenXR 1.0 that define `input/grip/pose` on both hands; the simple
/// controller, which every runtime must accept, first.
const PROFILES: [&str; 4] = [
    "/interaction_profiles/khr/simple_controller",
    "/interaction_profiles/oculus/touch_controller",
    "/interaction_profiles/valve/index_controller",
    "/interaction_profiles/htc/vive_controller",
];

/// Both hands' grips at one time, left then right (`None`: absent).
pub(super) type Grips = [Option<ControllerPose>; 2];

/// The input objects of one session (dropped with it: spaces, then action, then set).
pub(super) struct Controllers {
    spaces: [xr::Space; 2],
    grip: xr::Action<xr::Posef>,
    set: xr::ActionSet,
    hands: [xr::Path; 2],
    session: xr::Session<xr::AnyGraphics>,
}

impl Controllers {
    /// Makes the action set, suggests the bindings, attaches the set to `session` and creates
    /// the grip spaces. Also returns a line per profile the runtime refused (a note each);
    /// an error when it refused them all or any other step failed.
    pub(super) fn create(
        instance: &xr::Instance,
        session: &xr::Session<xr::AnyGraphics>,
    ) -> Result<(Controllers, Vec<String>), String> {
        let path =
            |p: &str| instance.string_to_path(p).map_err(|e| format!("xrStringToPath({p}): {e}"));
        let hands = [path(HANDS[0])?, path(HANDS[1])?];
        let set = instance
            .create_action_set("lingo_capture", "lingo capture", 0)
            .map_err(|e| format!("xrCreateActionSet: {e}"))?;
        let grip = set
            .create_action::<xr::Posef>("grip_pose", "Grip pose", &hands)
            .map_err(|e| format!("xrCreateAction(grip_pose): {e}"))?;
        let mut refused = Vec::new();
        for profile in PROFILES {
            let bindings = [
                xr::Binding::new(&grip, path(&format!("{}/input/grip/pose", HANDS[0]))?),
                xr::Binding::new(&grip, path(&format!("{}/input/grip/pose", HANDS[1]))?),
            ];
            if let Err(e) = instance.suggest_interaction_profile_bindings(path(profile)?, &bindings)
            {
                refused.push(format!("xrSuggestInteractionProfileBindings({profile}): {e}"));
            }
        }
        if refused.len() == PROFILES.len() {
            return Err(format!(
                "the runtime refused every controller profile: {}",
                refused.join("; ")
            ));
        }
        session
            .attach_action_sets(&[&set])
            .map_err(|e| format!("xrAttachSessionActionSets: {e}"))?;
        let space = |hand: xr::Path| {
            grip.create_space(session, hand, xr::Posef::IDENTITY)
                .map_err(|e| format!("xrCreateActionSpace(grip_pose): {e}"))
        };
        let spaces = [space(hands[0])?, space(hands[1])?];
        let me = Controllers { spaces, grip, set, hands, session: session.clone() };
        Ok((me, refused))
    }

    /// Syncs the actions when `focused` and locates both grips in `base` at `t`; both are
    /// absent while the session is not focused (a sync then makes every action inactive).
    pub(super) fn locate(
        &self,
        base: &xr::Space,
        t: xr::Time,
        focused: bool,
    ) -> Result<Grips, xr::sys::Result> {
        if !focused {
            return Ok([None, None]);
        }
        self.session.sync_actions(&[xr::ActiveActionSet::new(&self.set)])?;
        Ok([self.grip_at(0, base, t)?, self.grip_at(1, base, t)?])
    }

    fn grip_at(
        &self,
        hand: usize,
        base: &xr::Space,
        t: xr::Time,
    ) -> Result<Option<ControllerPose>, xr::sys::Result> {
        if !self.grip.is_active(&self.session, self.hands[hand])? {
            return Ok(None);
        }
        let loc = self.spaces[hand].locate(base, t)?;
        let bits = loc.location_flags.into_raw();
        let flags = LocationFlags::from_bits(bits);
        if !flags.position_valid && !flags.orientation_valid {
            return Ok(None);
        }
        let (p, q) = (loc.pose.position, loc.pose.orientation);
        Ok(Some(ControllerPose {
            position: [p.x, p.y, p.z],
            orientation_xyzw: [q.x, q.y, q.z, q.w],
            flags,
        }))
    }

    /// The current interaction profile of each hand, for a note (after a profile change).
    pub(super) fn profiles(&self, instance: &xr::Instance) -> String {
        let name = |hand: usize| match self.session.current_interaction_profile(self.hands[hand]) {
            Ok(p) if p == xr::Path::NULL => "none".to_string(),
            Ok(p) => {
                instance.path_to_string(p).unwrap_or_else(|e| format!("(xrPathToString: {e})"))
            }
            Err(e) => format!("(xrGetCurrentInteractionProfile: {e})"),
        };
        format!("left {}, right {}", name(0), name(1))
    }
}
