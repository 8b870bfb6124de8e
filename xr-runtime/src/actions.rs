//! The input system: semantic paths, action sets and actions, suggested bindings for four
//! controller profiles, attaching them to a session, `xrSyncActions`, pose action state and
//! action spaces (located in [`crate::ffi`] from the script's controller samples).
//!
//! Arguments are checked as the specification requires of a real runtime, so an application
//! that gets the order or the paths wrong fails here as it would on a headset: an action set
//! must be attached before its actions are synced, queried or given a space
//! (`XR_ERROR_ACTIONSET_NOT_ATTACHED`), sets are immutable once attached
//! (`XR_ERROR_ACTIONSETS_ALREADY_ATTACHED`), unknown profiles, binding paths and subaction paths
//! are `XR_ERROR_PATH_UNSUPPORTED`, and a sync outside the FOCUSED state answers
//! `XR_SESSION_NOT_FOCUSED` with every action inactive.
//!
//! The emulated controllers are a `khr/simple_controller` pair; an application that suggests
//! no bindings for it gets the first other known profile it suggested for, as real runtimes
//! remap. Only pose actions bound to `input/grip/pose` or `input/aim/pose` of a hand ever
//! become active, and only while the script has that hand's controller on.

#![allow(unsafe_code)]

use std::collections::{HashMap, HashSet};
use std::ffi::{CStr, c_char};

use openxr_sys as xr;
use xr::Handle as _;

use crate::ffi::{Runtime, Sess, guarded, session_of};

/// The hands' top-level user paths, in the order the script's `controllers` lists them.
pub(crate) const HANDS: [&str; 2] = ["/user/hand/left", "/user/hand/right"];

/// The other top-level user paths a subaction path may name.
const OTHER_USER_PATHS: [&str; 2] = ["/user/head", "/user/gamepad"];

/// The emulated device's own profile.
const NATIVE_PROFILE: &str = "/interaction_profiles/khr/simple_controller";

/// The profiles we accept suggestions for, with the components of each hand they define.
const PROFILES: [(&str, &[&str]); 4] = [
    (
        NATIVE_PROFILE,
        &[
            "input/select/click",
            "input/menu/click",
            "input/grip/pose",
            "input/aim/pose",
            "output/haptic",
        ],
    ),
    (
        "/interaction_profiles/oculus/touch_controller",
        &[
            "input/squeeze/value",
            "input/trigger/value",
            "input/trigger/touch",
            "input/thumbstick",
            "input/thumbstick/click",
            "input/grip/pose",
            "input/aim/pose",
            "output/haptic",
        ],
    ),
    (
        "/interaction_profiles/valve/index_controller",
        &[
            "input/system/click",
            "input/squeeze/value",
            "input/squeeze/force",
            "input/trigger/click",
            "input/trigger/value",
            "input/thumbstick",
            "input/grip/pose",
            "input/aim/pose",
            "output/haptic",
        ],
    ),
    (
        "/interaction_profiles/htc/vive_controller",
        &[
            "input/system/click",
            "input/squeeze/click",
            "input/menu/click",
            "input/trigger/click",
            "input/trigger/value",
            "input/trackpad",
            "input/grip/pose",
            "input/aim/pose",
            "output/haptic",
        ],
    ),
];

/// An instance's interned paths and suggested bindings.
#[derive(Debug, Default)]
pub(crate) struct InstInput {
    /// Path strings; `XrPath` `k` is `paths[k - 1]`.
    paths: Vec<String>,
    /// Profile path → (action, binding path) as last suggested.
    suggested: HashMap<u64, Vec<(u64, u64)>>,
}

impl InstInput {
    fn intern(&mut self, text: &str) -> u64 {
        if let Some(k) = self.paths.iter().position(|p| p == text) {
            return k as u64 + 1;
        }
        self.paths.push(text.to_string());
        self.paths.len() as u64
    }

    fn text(&self, path: u64) -> Option<&str> {
        let k = usize::try_from(path).ok()?.checked_sub(1)?;
        self.paths.get(k).map(String::as_str)
    }

    /// The hand (0 left, 1 right) a path names, if it is one of theirs.
    pub(crate) fn hand_of(&self, path: u64) -> Option<usize> {
        let text = self.text(path)?;
        HANDS.iter().position(|h| *h == text)
    }
}

/// A session's attached sets, bindings and the action states of its last sync.
#[derive(Debug, Default)]
pub(crate) struct SessInput {
    /// The attached action sets (empty until `xrAttachSessionActionSets`).
    attached: Vec<u64>,
    /// The profile the bindings came from, once attached (`None`: nothing suggested fits).
    profile: Option<u64>,
    /// (action, hand) pairs bound to a grip or aim pose.
    bound: HashSet<(u64, usize)>,
    /// (action, hand) pairs active as of the last sync.
    pub(crate) active: HashSet<(u64, usize)>,
}

pub(crate) struct ActionSetRec {
    pub(crate) instance: u64,
    name: String,
}

pub(crate) struct ActionRec {
    pub(crate) set: u64,
    name: String,
    ty: xr::ActionType,
    /// Subaction paths given at creation.
    subactions: Vec<u64>,
}

/// What an action space follows: an action, in one hand or (`None`) whichever is active.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ActionSpace {
    pub(crate) action: u64,
    pub(crate) hand: Option<usize>,
}

/// Whether `text` is a well-formed semantic path: `/`-separated non-empty elements of
/// `[a-z0-9-_.]`, not only dots, with no trailing `/`.
fn well_formed_path(text: &str) -> bool {
    let Some(rest) = text.strip_prefix('/') else { return false };
    !rest.is_empty()
        && rest.split('/').all(|e| {
            !e.is_empty()
                && e.bytes().any(|b| b != b'.')
                && e.bytes().all(|b| matches!(b, b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.'))
        })
}

/// Whether `text` is a well-formed action or action set name (one path element).
fn well_formed_name(text: &str) -> bool {
    well_formed_path(&format!("/{text}")) && !text.contains('/')
}

/// A fixed-size C string field as text (`None` when it has no NUL or is not UTF-8).
fn field_text(field: &[c_char]) -> Option<String> {
    let bytes: Vec<u8> = field.iter().map(|c| *c as u8).collect();
    let nul = bytes.iter().position(|b| *b == 0)?;
    String::from_utf8(bytes[..nul].to_vec()).ok()
}

fn input_of(rt: &mut Runtime, instance: u64) -> Result<&mut InstInput, xr::Result> {
    let inst = rt.instances.get_mut(&instance).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if inst.lost {
        return Err(xr::Result::ERROR_INSTANCE_LOST);
    }
    Ok(&mut inst.input)
}

/// Runs an entry point body that answers `Result<(), XrResult>`.
fn run(body: impl FnOnce(&mut Runtime) -> Result<xr::Result, xr::Result>) -> xr::Result {
    guarded(|rt| body(rt).unwrap_or_else(|e| e))
}

pub(crate) unsafe extern "system" fn string_to_path(
    instance: xr::Instance,
    path_string: *const c_char,
    path: *mut xr::Path,
) -> xr::Result {
    if path_string.is_null() || path.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; the caller passes a NUL-terminated string.
    let text = unsafe { CStr::from_ptr(path_string) }.to_str().unwrap_or("");
    run(|rt| {
        let input = input_of(rt, instance.into_raw())?;
        if !well_formed_path(text) {
            return Err(xr::Result::ERROR_PATH_FORMAT_INVALID);
        }
        let k = input.intern(text);
        // SAFETY: checked non-null above.
        unsafe { *path = xr::Path::from_raw(k) };
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) unsafe extern "system" fn path_to_string(
    instance: xr::Instance,
    path: xr::Path,
    capacity: u32,
    count_out: *mut u32,
    buffer: *mut c_char,
) -> xr::Result {
    if count_out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    run(|rt| {
        let input = input_of(rt, instance.into_raw())?;
        let text = input.text(path.into_raw()).ok_or(xr::Result::ERROR_PATH_INVALID)?;
        let needed = text.len() + 1;
        // SAFETY: checked non-null.
        unsafe { *count_out = needed as u32 };
        if capacity == 0 {
            return Ok(xr::Result::SUCCESS);
        }
        if (capacity as usize) < needed || buffer.is_null() {
            return Err(xr::Result::ERROR_SIZE_INSUFFICIENT);
        }
        for (i, b) in text.bytes().chain([0]).enumerate() {
            // SAFETY: the caller provides `capacity` >= `needed` writable chars.
            unsafe { buffer.add(i).write(b as c_char) };
        }
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) unsafe extern "system" fn create_action_set(
    instance: xr::Instance,
    info: *const xr::ActionSetCreateInfo,
    out: *mut xr::ActionSet,
) -> xr::Result {
    if info.is_null() || out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*info };
    if info.ty != xr::ActionSetCreateInfo::TYPE {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    run(|rt| {
        let ih = instance.into_raw();
        input_of(rt, ih)?;
        let name = field_text(&info.action_set_name).filter(|n| well_formed_name(n));
        let name = name.ok_or(xr::Result::ERROR_PATH_FORMAT_INVALID)?;
        if field_text(&info.localized_action_set_name).is_none_or(|n| n.is_empty()) {
            return Err(xr::Result::ERROR_LOCALIZED_NAME_INVALID);
        }
        if rt.action_sets.values().any(|s| s.instance == ih && s.name == name) {
            return Err(xr::Result::ERROR_NAME_DUPLICATED);
        }
        let h = rt.handle();
        rt.action_sets.insert(h, ActionSetRec { instance: ih, name });
        // SAFETY: checked non-null above.
        unsafe { *out = xr::ActionSet::from_raw(h) };
        Ok(xr::Result::SUCCESS)
    })
}

/// Whether any session has attached `set`.
fn attached_anywhere(rt: &Runtime, set: u64) -> bool {
    rt.sessions.values().any(|s| s.input.attached.contains(&set))
}

pub(crate) unsafe extern "system" fn destroy_action_set(set: xr::ActionSet) -> xr::Result {
    run(|rt| {
        let h = set.into_raw();
        rt.action_sets.remove(&h).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        rt.actions.retain(|_, a| a.set != h);
        Ok(xr::Result::SUCCESS)
    })
}

/// The subaction paths of a create info, each a distinct top-level user path.
fn subaction_paths(
    rt: &Runtime,
    instance: u64,
    info: &xr::ActionCreateInfo,
) -> Result<Vec<u64>, xr::Result> {
    let n = info.count_subaction_paths as usize;
    if n > 0 && info.subaction_paths.is_null() {
        return Err(xr::Result::ERROR_VALIDATION_FAILURE);
    }
    let input = &rt.instances.get(&instance).ok_or(xr::Result::ERROR_HANDLE_INVALID)?.input;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        // SAFETY: the array holds `count_subaction_paths` paths (checked non-null above).
        let p = unsafe { *info.subaction_paths.add(i) }.into_raw();
        let text = input.text(p).ok_or(xr::Result::ERROR_PATH_INVALID)?;
        let user = HANDS.contains(&text) || OTHER_USER_PATHS.contains(&text);
        if !user || out.contains(&p) {
            return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
        }
        out.push(p);
    }
    Ok(out)
}

pub(crate) unsafe extern "system" fn create_action(
    set: xr::ActionSet,
    info: *const xr::ActionCreateInfo,
    out: *mut xr::Action,
) -> xr::Result {
    if info.is_null() || out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*info };
    if info.ty != xr::ActionCreateInfo::TYPE {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    run(|rt| {
        let sh = set.into_raw();
        let instance = rt.action_sets.get(&sh).ok_or(xr::Result::ERROR_HANDLE_INVALID)?.instance;
        input_of(rt, instance)?;
        if attached_anywhere(rt, sh) {
            return Err(xr::Result::ERROR_ACTIONSETS_ALREADY_ATTACHED);
        }
        let name = field_text(&info.action_name).filter(|n| well_formed_name(n));
        let name = name.ok_or(xr::Result::ERROR_PATH_FORMAT_INVALID)?;
        if field_text(&info.localized_action_name).is_none_or(|n| n.is_empty()) {
            return Err(xr::Result::ERROR_LOCALIZED_NAME_INVALID);
        }
        if rt.actions.values().any(|a| a.set == sh && a.name == name) {
            return Err(xr::Result::ERROR_NAME_DUPLICATED);
        }
        use xr::ActionType as T;
        let known = [T::BOOLEAN_INPUT, T::FLOAT_INPUT, T::VECTOR2F_INPUT, T::POSE_INPUT];
        if !known.contains(&info.action_type) && info.action_type != T::VIBRATION_OUTPUT {
            return Err(xr::Result::ERROR_VALIDATION_FAILURE);
        }
        let subactions = subaction_paths(rt, instance, info)?;
        let h = rt.handle();
        rt.actions.insert(h, ActionRec { set: sh, name, ty: info.action_type, subactions });
        // SAFETY: checked non-null above.
        unsafe { *out = xr::Action::from_raw(h) };
        Ok(xr::Result::SUCCESS)
    })
}

pub(crate) unsafe extern "system" fn destroy_action(action: xr::Action) -> xr::Result {
    run(|rt| {
        rt.actions.remove(&action.into_raw()).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        Ok(xr::Result::SUCCESS)
    })
}

/// Checks one suggested binding of `profile` (components of `known`) for `instance`.
fn check_binding(
    rt: &Runtime,
    instance: u64,
    known: &[&str],
    b: &xr::ActionSuggestedBinding,
) -> Result<(u64, u64), xr::Result> {
    let ah = b.action.into_raw();
    let action = rt.actions.get(&ah).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    let set = rt.action_sets.get(&action.set).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if set.instance != instance {
        return Err(xr::Result::ERROR_HANDLE_INVALID);
    }
    if attached_anywhere(rt, action.set) {
        return Err(xr::Result::ERROR_ACTIONSETS_ALREADY_ATTACHED);
    }
    let input = &rt.instances.get(&instance).ok_or(xr::Result::ERROR_HANDLE_INVALID)?.input;
    let path = b.binding.into_raw();
    let text = input.text(path).ok_or(xr::Result::ERROR_PATH_INVALID)?;
    let fits = HANDS.iter().any(|hand| {
        text.strip_prefix(hand)
            .and_then(|rest| rest.strip_prefix('/'))
            .is_some_and(|component| known.contains(&component))
    });
    if !fits {
        return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
    }
    Ok((ah, path))
}

pub(crate) unsafe extern "system" fn suggest_interaction_profile_bindings(
    instance: xr::Instance,
    info: *const xr::InteractionProfileSuggestedBinding,
) -> xr::Result {
    if info.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*info };
    let n = info.count_suggested_bindings as usize;
    if info.ty != xr::InteractionProfileSuggestedBinding::TYPE
        || n == 0
        || info.suggested_bindings.is_null()
    {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    run(|rt| {
        let ih = instance.into_raw();
        let input = input_of(rt, ih)?;
        let profile = info.interaction_profile.into_raw();
        let text = input.text(profile).ok_or(xr::Result::ERROR_PATH_INVALID)?;
        let known = PROFILES.iter().find(|(p, _)| *p == text).map(|(_, c)| *c);
        let known = known.ok_or(xr::Result::ERROR_PATH_UNSUPPORTED)?;
        let mut bindings = Vec::with_capacity(n);
        for i in 0..n {
            // SAFETY: the array holds `count_suggested_bindings` bindings (checked non-null).
            let b = unsafe { &*info.suggested_bindings.add(i) };
            bindings.push(check_binding(rt, ih, known, b)?);
        }
        input_of(rt, ih)?.suggested.insert(profile, bindings);
        Ok(xr::Result::SUCCESS)
    })
}

/// The profile a session's bindings come from and its (action, hand) pose bindings.
fn resolve_bindings(
    rt: &Runtime,
    instance: u64,
    sets: &[u64],
) -> (Option<u64>, HashSet<(u64, usize)>) {
    let Some(inst) = rt.instances.get(&instance) else { return (None, HashSet::new()) };
    let input = &inst.input;
    let profile = PROFILES.iter().find_map(|(name, _)| {
        let k = input.paths.iter().position(|p| p == name)? as u64 + 1;
        input.suggested.contains_key(&k).then_some(k)
    });
    let mut bound = HashSet::new();
    for &(action, path) in profile.and_then(|p| input.suggested.get(&p)).into_iter().flatten() {
        let Some(rec) = rt.actions.get(&action) else { continue };
        if rec.ty != xr::ActionType::POSE_INPUT || !sets.contains(&rec.set) {
            continue;
        }
        let Some(text) = input.text(path) else { continue };
        for (hand, user) in HANDS.iter().enumerate() {
            let pose = [format!("{user}/input/grip/pose"), format!("{user}/input/aim/pose")];
            if pose.iter().any(|p| p == text) {
                bound.insert((action, hand));
            }
        }
    }
    (profile, bound)
}

pub(crate) unsafe extern "system" fn attach_session_action_sets(
    session: xr::Session,
    info: *const xr::SessionActionSetsAttachInfo,
) -> xr::Result {
    if info.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*info };
    let n = info.count_action_sets as usize;
    if info.ty != xr::SessionActionSetsAttachInfo::TYPE || n == 0 || info.action_sets.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    run(|rt| {
        let h = session.into_raw();
        let sess = session_of(rt, h)?;
        if !sess.input.attached.is_empty() {
            return Err(xr::Result::ERROR_ACTIONSETS_ALREADY_ATTACHED);
        }
        let instance = sess.instance;
        let mut sets = Vec::with_capacity(n);
        for i in 0..n {
            // SAFETY: the array holds `count_action_sets` handles (checked non-null).
            let set = unsafe { *info.action_sets.add(i) }.into_raw();
            match rt.action_sets.get(&set) {
                Some(s) if s.instance == instance => sets.push(set),
                _ => return Err(xr::Result::ERROR_HANDLE_INVALID),
            }
        }
        let (profile, bound) = resolve_bindings(rt, instance, &sets);
        let sess = session_of(rt, h)?;
        sess.input = SessInput { attached: sets, profile, bound, active: HashSet::new() };
        Ok(xr::Result::SUCCESS)
    })
}

/// The (set, subaction filter) pairs of a sync info, each set attached to `sess`.
fn active_sets(
    rt: &Runtime,
    sess: &Sess,
    info: &xr::ActionsSyncInfo,
) -> Result<Vec<(u64, u64)>, xr::Result> {
    let n = info.count_active_action_sets as usize;
    if n > 0 && info.active_action_sets.is_null() {
        return Err(xr::Result::ERROR_VALIDATION_FAILURE);
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        // SAFETY: the array holds `count_active_action_sets` entries (checked non-null).
        let a = unsafe { *info.active_action_sets.add(i) };
        let set = a.action_set.into_raw();
        if !rt.action_sets.contains_key(&set) {
            return Err(xr::Result::ERROR_HANDLE_INVALID);
        }
        if !sess.input.attached.contains(&set) {
            return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
        }
        let sub = a.subaction_path.into_raw();
        let named = rt.actions.values().any(|r| r.set == set && r.subactions.contains(&sub));
        if sub != 0 && !named {
            return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
        }
        out.push((set, sub));
    }
    Ok(out)
}

pub(crate) unsafe extern "system" fn sync_actions(
    session: xr::Session,
    info: *const xr::ActionsSyncInfo,
) -> xr::Result {
    if info.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*info };
    if info.ty != xr::ActionsSyncInfo::TYPE {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    run(|rt| {
        let h = session.into_raw();
        session_of(rt, h)?;
        let sess = rt.sessions.get(&h).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let sets = active_sets(rt, sess, info)?;
        let focused = sess.state == xr::SessionState::FOCUSED;
        let inst = rt.instances.get(&sess.instance).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let script_now = inst.xr_now() - inst.script.xr_time_base_ns;
        let on =
            |hand: usize| inst.script.controller_at(hand, script_now).is_some_and(|c| c.active);
        let input = &inst.input;
        let active: HashSet<(u64, usize)> = sess
            .input
            .bound
            .iter()
            .copied()
            .filter(|&(action, hand)| {
                let set = rt.actions.get(&action).map(|a| a.set);
                let hand_path = input.paths.iter().position(|p| p == HANDS[hand]);
                let wanted = |&(s, sub): &(u64, u64)| {
                    Some(s) == set && (sub == 0 || hand_path.map(|k| k as u64 + 1) == Some(sub))
                };
                focused && on(hand) && sets.iter().any(wanted)
            })
            .collect();
        let sess = session_of(rt, h)?;
        sess.input.active = active;
        Ok(if focused { xr::Result::SUCCESS } else { xr::Result::SESSION_NOT_FOCUSED })
    })
}

/// An action of type `ty` whose set `sess` has attached, and the hand `subaction` names
/// (`None` for `XR_NULL_PATH`); the errors a real runtime gives otherwise.
fn attached_action(
    rt: &Runtime,
    sess: &Sess,
    action: u64,
    subaction: u64,
    ty: xr::ActionType,
) -> Result<Option<usize>, xr::Result> {
    let rec = rt.actions.get(&action).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if rec.ty != ty {
        return Err(xr::Result::ERROR_ACTION_TYPE_MISMATCH);
    }
    if !sess.input.attached.contains(&rec.set) {
        return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
    }
    if subaction == 0 {
        return Ok(None);
    }
    if !rec.subactions.contains(&subaction) {
        return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
    }
    let input = &rt.instances.get(&sess.instance).ok_or(xr::Result::ERROR_HANDLE_INVALID)?.input;
    Ok(input.hand_of(subaction))
}

/// Whether `action` is active in `hand` (any hand for `None`) as of the session's last sync.
pub(crate) fn is_active(sess: &Sess, action: u64, hand: Option<usize>) -> Option<usize> {
    (0..HANDS.len())
        .filter(|h| hand.is_none_or(|want| want == *h))
        .find(|h| sess.input.active.contains(&(action, *h)))
}

pub(crate) unsafe extern "system" fn get_action_state_pose(
    session: xr::Session,
    info: *const xr::ActionStateGetInfo,
    state: *mut xr::ActionStatePose,
) -> xr::Result {
    if info.is_null() || state.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*info };
    if info.ty != xr::ActionStateGetInfo::TYPE {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    run(|rt| {
        let h = session.into_raw();
        session_of(rt, h)?;
        let sess = rt.sessions.get(&h).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        let (action, sub) = (info.action.into_raw(), info.subaction_path.into_raw());
        let hand = attached_action(rt, sess, action, sub, xr::ActionType::POSE_INPUT)?;
        // A subaction path that is a user path but no hand (e.g. /user/head) is never active.
        let active = (sub == 0 || hand.is_some()) && is_active(sess, action, hand).is_some();
        // SAFETY: checked non-null; the caller owns the struct.
        unsafe { (*state).is_active = if active { xr::TRUE } else { xr::FALSE } };
        Ok(xr::Result::SUCCESS)
    })
}

/// Checks an action space's create info for `session`; the action and hand it follows.
pub(crate) fn action_space(
    rt: &mut Runtime,
    session: u64,
    info: &xr::ActionSpaceCreateInfo,
) -> Result<ActionSpace, xr::Result> {
    if info.ty != xr::ActionSpaceCreateInfo::TYPE {
        return Err(xr::Result::ERROR_VALIDATION_FAILURE);
    }
    session_of(rt, session)?;
    let sess = rt.sessions.get(&session).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    let (action, sub) = (info.action.into_raw(), info.subaction_path.into_raw());
    let hand = attached_action(rt, sess, action, sub, xr::ActionType::POSE_INPUT)?;
    if sub != 0 && hand.is_none() {
        // A head or gamepad subaction: we emulate no such device.
        return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
    }
    Ok(ActionSpace { action, hand })
}

pub(crate) unsafe extern "system" fn get_current_interaction_profile(
    session: xr::Session,
    top_level_user_path: xr::Path,
    out: *mut xr::InteractionProfileState,
) -> xr::Result {
    if out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    run(|rt| {
        let h = session.into_raw();
        session_of(rt, h)?;
        let sess = rt.sessions.get(&h).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
        if sess.input.attached.is_empty() {
            return Err(xr::Result::ERROR_ACTIONSET_NOT_ATTACHED);
        }
        let input =
            &rt.instances.get(&sess.instance).ok_or(xr::Result::ERROR_HANDLE_INVALID)?.input;
        let user = top_level_user_path.into_raw();
        let text = input.text(user).ok_or(xr::Result::ERROR_PATH_INVALID)?;
        if !HANDS.contains(&text) && !OTHER_USER_PATHS.contains(&text) {
            return Err(xr::Result::ERROR_PATH_UNSUPPORTED);
        }
        let profile =
            if input.hand_of(user).is_some() { sess.input.profile.unwrap_or(0) } else { 0 };
        // SAFETY: checked non-null; the caller owns the struct.
        unsafe { (*out).interaction_profile = xr::Path::from_raw(profile) };
        Ok(xr::Result::SUCCESS)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_syntax_follows_the_specification() {
        for good in ["/user/hand/left", "/interaction_profiles/khr/simple_controller", "/a.b/c-d_e"]
        {
            assert!(well_formed_path(good), "{good}");
        }
        for bad in ["", "/", "user/hand", "/user/", "/user//hand", "/User", "/a/..", "/a b"] {
            assert!(!well_formed_path(bad), "{bad}");
        }
        assert!(well_formed_name("lingo_capture") && !well_formed_name("a/b"));
        assert!(!well_formed_name("") && !well_formed_name("Grip"));
    }
}
