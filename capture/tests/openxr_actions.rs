//! Our test runtime's action system answers wrong calls as the OpenXR specification requires
//! of a real runtime, through the real Khronos loader: the headset source's controller code
//! is only as well tested as the runtime is strict. Each case below is a call in the wrong
//! order or with a wrong path, and the result code the specification names for it.

#![cfg(feature = "openxr")]
#![allow(unsafe_code)]
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap, helpers included

mod openxr_common;

use openxr as xr;
use xr::sys::Handle as _;

/// A headless instance and session on our runtime, through the loader.
fn session() -> (xr::Instance, xr::Session<xr::Headless>) {
    let path = std::path::Path::new(lingo_capture::openxr::LOADER_LIB);
    // SAFETY: the library is the Khronos loader, which defines every core entry point.
    let entry = unsafe { xr::Entry::load_from(path, &()) }.expect("load the OpenXR loader");
    let mut exts = xr::ExtensionSet::default();
    exts.mnd_headless = true;
    let app = xr::ApplicationInfo {
        application_name: "openxr_actions",
        api_version: xr::Version::new(1, 0, 0),
        ..xr::ApplicationInfo::default()
    };
    let instance = entry.create_instance(&app, &exts, &[], &()).expect("xrCreateInstance");
    let system = instance.system(xr::FormFactor::HEAD_MOUNTED_DISPLAY).expect("xrGetSystem");
    // SAFETY: a headless session takes no graphics objects; `system` is the instance's.
    let (session, _, _) = unsafe {
        instance.create_session::<xr::Headless>(system, &xr::headless::SessionCreateInfo {})
    }
    .expect("xrCreateSession");
    (instance, session)
}

/// `xrSyncActions` with its raw result (the crate folds success codes into `Ok`).
fn raw_sync(
    instance: &xr::Instance,
    session: &xr::Session<xr::Headless>,
    set: &xr::ActionSet,
) -> xr::sys::Result {
    let active =
        xr::sys::ActiveActionSet { action_set: set.as_raw(), subaction_path: xr::Path::NULL };
    let info = xr::sys::ActionsSyncInfo {
        ty: xr::sys::ActionsSyncInfo::TYPE,
        next: std::ptr::null(),
        count_active_action_sets: 1,
        active_action_sets: &active,
    };
    // SAFETY: valid session handle and a sync info that lives across the call.
    unsafe { (instance.fp().sync_actions)(session.as_raw(), &info) }
}

/// Drains the instance's events until the session is FOCUSED (headless: right after begin).
fn wait_focused(instance: &xr::Instance, session: &xr::Session<xr::Headless>) {
    let mut buf = xr::EventDataBuffer::new();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    loop {
        if let Some(xr::Event::SessionStateChanged(s)) =
            instance.poll_event(&mut buf).expect("xrPollEvent")
        {
            match s.state() {
                xr::SessionState::READY => session
                    .begin(xr::ViewConfigurationType::PRIMARY_STEREO)
                    .map(|_| ())
                    .expect("xrBeginSession"),
                xr::SessionState::FOCUSED => return,
                _ => {}
            }
        }
        assert!(std::time::Instant::now() < deadline, "the session never became FOCUSED");
    }
}

/// The probe's objects: a set with a pose action for both hands and a boolean one.
struct Probe {
    set: xr::ActionSet,
    grip: xr::Action<xr::Posef>,
    click: xr::Action<bool>,
    left: xr::Path,
    right: xr::Path,
}

/// Paths, names and subaction paths: malformed or duplicate ones are refused.
fn paths_and_names(instance: &xr::Instance) -> Probe {
    use xr::sys::Result as R;
    assert_eq!(instance.string_to_path("/user//hand").unwrap_err(), R::ERROR_PATH_FORMAT_INVALID);
    assert_eq!(instance.string_to_path("user/hand").unwrap_err(), R::ERROR_PATH_FORMAT_INVALID);
    let left = instance.string_to_path("/user/hand/left").unwrap();
    let right = instance.string_to_path("/user/hand/right").unwrap();
    assert_eq!(instance.string_to_path("/user/hand/left").unwrap(), left);
    assert_eq!(instance.path_to_string(right).unwrap(), "/user/hand/right");
    let unknown = instance.path_to_string(xr::Path::from_raw(9999));
    assert_eq!(unknown.unwrap_err(), R::ERROR_PATH_INVALID);
    let bad = instance.create_action_set("Bad Name", "x", 0);
    assert_eq!(bad.err(), Some(R::ERROR_PATH_FORMAT_INVALID));
    let set = instance.create_action_set("probe", "Probe", 0).unwrap();
    let again = instance.create_action_set("probe", "Again", 0);
    assert_eq!(again.err(), Some(R::ERROR_NAME_DUPLICATED));
    let not_user = instance.string_to_path("/user/hand/left/input").unwrap();
    let bad = set.create_action::<xr::Posef>("bad", "Bad", &[not_user]);
    assert_eq!(bad.err(), Some(R::ERROR_PATH_UNSUPPORTED));
    let grip = set.create_action::<xr::Posef>("grip", "Grip", &[left, right]).unwrap();
    let click = set.create_action::<bool>("click", "Click", &[left]).unwrap();
    Probe { set, grip, click, left, right }
}

/// Bindings and use before attaching, then the attach and what is frozen after it.
fn bindings_and_attach(instance: &xr::Instance, session: &xr::Session<xr::Headless>, pr: &Probe) {
    use xr::sys::Result as R;
    let p = |s: &str| instance.string_to_path(s).unwrap();
    let simple = p("/interaction_profiles/khr/simple_controller");
    let grip_left = p("/user/hand/left/input/grip/pose");
    let suggest = |profile, binding| {
        instance
            .suggest_interaction_profile_bindings(profile, &[xr::Binding::new(&pr.grip, binding)])
    };
    let unknown = suggest(p("/interaction_profiles/acme/wand"), grip_left);
    assert_eq!(unknown.unwrap_err(), R::ERROR_PATH_UNSUPPORTED);
    let wrong = suggest(simple, p("/user/hand/left/input/thumbstick"));
    assert_eq!(wrong.unwrap_err(), R::ERROR_PATH_UNSUPPORTED);

    // Before attaching: no sync, no state, no space, no profile.
    assert_eq!(raw_sync(instance, session, &pr.set), R::ERROR_ACTIONSET_NOT_ATTACHED);
    let state = pr.grip.is_active(session, pr.left);
    assert_eq!(state.unwrap_err(), R::ERROR_ACTIONSET_NOT_ATTACHED);
    let space = pr.grip.create_space(session, pr.left, xr::Posef::IDENTITY);
    assert_eq!(space.err(), Some(R::ERROR_ACTIONSET_NOT_ATTACHED));
    let profile = session.current_interaction_profile(pr.left);
    assert_eq!(profile.unwrap_err(), R::ERROR_ACTIONSET_NOT_ATTACHED);

    let bindings = [
        xr::Binding::new(&pr.grip, grip_left),
        xr::Binding::new(&pr.click, p("/user/hand/left/input/select/click")),
    ];
    instance.suggest_interaction_profile_bindings(simple, &bindings).unwrap();
    session.attach_action_sets(&[&pr.set]).unwrap();

    // Attached sets are frozen.
    let twice = session.attach_action_sets(&[&pr.set]);
    assert_eq!(twice.unwrap_err(), R::ERROR_ACTIONSETS_ALREADY_ATTACHED);
    let late = pr.set.create_action::<xr::Posef>("late", "Late", &[]);
    assert_eq!(late.err(), Some(R::ERROR_ACTIONSETS_ALREADY_ATTACHED));
    assert_eq!(suggest(simple, grip_left).unwrap_err(), R::ERROR_ACTIONSETS_ALREADY_ATTACHED);

    // Types and subaction paths of the queries.
    assert_eq!(pr.click.create_space_probe(session, pr.left), R::ERROR_ACTION_TYPE_MISMATCH);
    let head = p("/user/head");
    assert_eq!(pr.grip.is_active(session, head).unwrap_err(), R::ERROR_PATH_UNSUPPORTED);
    assert_eq!(session.current_interaction_profile(pr.left).unwrap(), simple);
    assert_eq!(session.current_interaction_profile(head).unwrap(), xr::Path::NULL);
}

#[test]
fn wrong_calls_get_the_result_codes_the_specification_names() {
    let Some((lib, dir)) = openxr_common::prerequisites("openxr_actions") else { return };
    openxr_common::set_env("XR_RUNTIME_JSON", openxr_common::write_manifest(dir.path(), &lib));
    let q = [0.0, 0.0, 0.0, 1.0];
    let still =
        |p: [f32; 3]| serde_json::json!([{ "t_s": 0.0, "position": p, "orientation_xyzw": q }]);
    let script = serde_json::json!({
        "samples": still([0.0, 1.6, 0.0]),
        "controllers": { "left": still([-0.2, 1.0, -0.3]) },
    });
    openxr_common::set_env("LINGO_XR_SCRIPT", script.to_string());
    openxr_common::remove_env("LINGO_XR_NO_HEADLESS");
    let (instance, session) = session();
    use xr::sys::Result as R;

    let pr = paths_and_names(&instance);
    bindings_and_attach(&instance, &session, &pr);
    let grip_space = pr.grip.create_space(&session, pr.left, xr::Posef::IDENTITY).unwrap();
    let stage = xr::ReferenceSpaceType::STAGE;
    let stage = session.create_reference_space(stage, xr::Posef::IDENTITY).unwrap();

    // Not focused yet (the session has not begun): the sync says so, nothing is active and
    // the grip is not located.
    assert_eq!(raw_sync(&instance, &session, &pr.set), R::SESSION_NOT_FOCUSED);
    assert!(!pr.grip.is_active(&session, pr.left).unwrap());
    let t = xr::Time::from_nanos(2_000_000_000);
    let flags = grip_space.locate(&stage, t).unwrap().location_flags;
    assert_eq!(flags, xr::SpaceLocationFlags::EMPTY);

    // Focused: the left grip is active and where the script puts it; the right has no
    // controller, so its grip stays inactive.
    wait_focused(&instance, &session);
    assert_eq!(raw_sync(&instance, &session, &pr.set), R::SUCCESS);
    assert!(pr.grip.is_active(&session, pr.left).unwrap());
    assert!(!pr.grip.is_active(&session, pr.right).unwrap());
    let loc = grip_space.locate(&stage, t).unwrap();
    assert_eq!(loc.location_flags.into_raw(), 0xF);
    let p = loc.pose.position;
    assert_eq!([p.x, p.y, p.z], [-0.2, 1.0, -0.3]);
}

/// `xrCreateActionSpace` of a non-pose action, with its raw result (the crate only offers
/// spaces of pose actions).
trait SpaceProbe {
    fn create_space_probe(
        &self,
        session: &xr::Session<xr::Headless>,
        hand: xr::Path,
    ) -> xr::sys::Result;
}

impl SpaceProbe for xr::Action<bool> {
    fn create_space_probe(
        &self,
        session: &xr::Session<xr::Headless>,
        hand: xr::Path,
    ) -> xr::sys::Result {
        let info = xr::sys::ActionSpaceCreateInfo {
            ty: xr::sys::ActionSpaceCreateInfo::TYPE,
            next: std::ptr::null(),
            action: self.as_raw(),
            subaction_path: hand,
            pose_in_action_space: xr::Posef::IDENTITY,
        };
        let mut out = xr::sys::Space::from_raw(0);
        // SAFETY: valid session and action handles, an info and out slot that live across the
        // call; a space it made would leak, but the call is expected to fail.
        unsafe { (self.instance().fp().create_action_space)(session.as_raw(), &info, &mut out) }
    }
}
