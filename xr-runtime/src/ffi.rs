//! The OpenXR entry points: loader negotiation, `xrGetInstanceProcAddr` and the functions a
//! headless or Vulkan-bound session needs (the Vulkan functions are in [`crate::vulkan`], the
//! frame loop in [`crate::frames`], the input system in [`crate::actions`]). Everything else
//! answers `XR_ERROR_FUNCTION_UNSUPPORTED`.
//!
//! State lives in one process-wide table behind a mutex, keyed by handle values (counters, never
//! pointers), so a stale or foreign handle is answered with `XR_ERROR_HANDLE_INVALID` instead
//! of being dereferenced. Every entry point runs under `catch_unwind`, so no Rust panic crosses
//! into the loader; pointers from the caller are checked for null before use.

#![allow(unsafe_code)]

use std::collections::{HashMap, VecDeque};
use std::ffi::{CStr, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use openxr_sys as xr;
use xr::Handle as _;

use crate::actions::{ActionRec, ActionSetRec, ActionSpace, InstInput, SessInput};
use crate::frames::FrameClock;
use crate::pose::Pose;
use crate::script::{FLAGS_ALL, Script};
use crate::vulkan::VkObjects;

/// Our runtime's own version, reported by `xrGetInstanceProperties`.
const RUNTIME_VERSION: xr::Version = xr::Version::new(0, 1, 0);
/// The one system we offer.
pub(crate) const SYSTEM_ID: u64 = 1;

/// Set once a scripted runtime loss has happened in this process, so the instance the
/// application creates afterwards runs to the end of the script.
static LOST_ONCE: AtomicBool = AtomicBool::new(false);

static STATE: Mutex<Option<Runtime>> = Mutex::new(None);

#[derive(Default)]
pub(crate) struct Runtime {
    next_handle: u64,
    pub(crate) instances: HashMap<u64, Inst>,
    pub(crate) sessions: HashMap<u64, Sess>,
    spaces: HashMap<u64, Space>,
    pub(crate) action_sets: HashMap<u64, ActionSetRec>,
    pub(crate) actions: HashMap<u64, ActionRec>,
}

pub(crate) struct Inst {
    pub(crate) script: Arc<Script>,
    pub(crate) epoch_mono_ns: i64,
    headless: bool,
    timespec: bool,
    /// `XR_KHR_vulkan_enable2` enabled.
    pub(crate) vulkan2: bool,
    /// `xrGetVulkanGraphicsRequirements2KHR` called (a bound session needs it first).
    pub(crate) requirements_queried: bool,
    /// The Vulkan objects made through `XR_KHR_vulkan_enable2`.
    pub(crate) vk: Option<VkObjects>,
    pub(crate) lost: bool,
    events: VecDeque<Event>,
    /// Paths and suggested bindings.
    pub(crate) input: InstInput,
}

enum Event {
    State { session: u64, state: xr::SessionState, time: i64 },
    LossPending { time: i64 },
}

pub(crate) struct Sess {
    pub(crate) instance: u64,
    pub(crate) state: xr::SessionState,
    pub(crate) running: bool,
    /// Bound to a Vulkan device (else headless): focus waits for the first ended frame.
    pub(crate) graphics: bool,
    pub(crate) frame: FrameClock,
    /// Attached action sets and action states.
    pub(crate) input: SessInput,
}

/// What a space's origin follows.
#[derive(Clone, Copy)]
enum SpaceKind {
    Reference(xr::ReferenceSpaceType),
    Action(ActionSpace),
}

struct Space {
    session: u64,
    kind: SpaceKind,
    offset: Pose,
}

impl Runtime {
    pub(crate) fn handle(&mut self) -> u64 {
        self.next_handle += 1;
        self.next_handle
    }
}

fn state() -> MutexGuard<'static, Option<Runtime>> {
    // A panic while the lock was held left consistent-enough maps behind (each entry point
    // mutates one table at a time); keep serving rather than failing every later call.
    STATE.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Runs an entry point body, turning a panic into `XR_ERROR_RUNTIME_FAILURE`.
pub(crate) fn guarded(body: impl FnOnce(&mut Runtime) -> xr::Result) -> xr::Result {
    catch_unwind(AssertUnwindSafe(|| {
        let mut guard = state();
        let rt = guard.get_or_insert_with(Runtime::default);
        body(rt)
    }))
    .unwrap_or(xr::Result::ERROR_RUNTIME_FAILURE)
}

/// `CLOCK_MONOTONIC` now, ns.
pub(crate) fn monotonic_ns() -> i64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    timespec_ns(&ts)
}

fn timespec_ns(ts: &libc::timespec) -> i64 {
    ts.tv_sec.saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec)
}

impl Inst {
    pub(crate) fn xr_time_of_mono(&self, mono_ns: i64) -> i64 {
        mono_ns - self.epoch_mono_ns + self.script.xr_time_base_ns
    }

    pub(crate) fn xr_now(&self) -> i64 {
        self.xr_time_of_mono(monotonic_ns())
    }

    /// Starts the scripted runtime loss when its time has come.
    fn check_loss(&mut self) {
        let Some(at) = self.script.lose_runtime_at_ns else { return };
        let now = self.xr_now();
        if !self.lost
            && now - self.script.xr_time_base_ns >= at
            && !LOST_ONCE.swap(true, Ordering::SeqCst)
        {
            self.lost = true;
            self.events.push_back(Event::LossPending { time: now });
        }
    }

    /// The pose and location flags of a reference space's origin in STAGE at `time`.
    fn reference_in_stage(&self, kind: xr::ReferenceSpaceType, time: i64) -> (Pose, u64) {
        match kind {
            xr::ReferenceSpaceType::VIEW => {
                let s = self.script.sample_at(time - self.script.xr_time_base_ns);
                (Pose::from_script(&s.pose), s.flags)
            }
            xr::ReferenceSpaceType::LOCAL => {
                (Pose::from_script(&self.script.local_in_stage), FLAGS_ALL)
            }
            _ => (Pose::IDENTITY, FLAGS_ALL),
        }
    }
}

/// The pose and location flags of a space's origin (before its offset) in STAGE at `time`:
/// a reference space's, or an action space's controller as the script has it, untracked
/// (flags 0) unless the action was active in that hand at the session's last sync.
fn origin_in_stage(sess: &Sess, inst: &Inst, kind: SpaceKind, time: i64) -> (Pose, u64) {
    match kind {
        SpaceKind::Reference(r) => inst.reference_in_stage(r, time),
        SpaceKind::Action(a) => {
            let hand = crate::actions::is_active(sess, a.action, a.hand);
            let at = time - inst.script.xr_time_base_ns;
            match hand.and_then(|h| inst.script.controller_at(h, at)) {
                Some(c) if c.active => (Pose::from_script(&c.pose), c.flags),
                _ => (Pose::IDENTITY, 0),
            }
        }
    }
}

fn load_script() -> Result<Script, String> {
    match std::env::var("LINGO_XR_SCRIPT") {
        Err(_) => Ok(Script::still()),
        Ok(value) if value.trim_start().starts_with('{') => {
            Script::parse(&value, "LINGO_XR_SCRIPT").map_err(|e| e.0)
        }
        Ok(path) => {
            let text = std::fs::read_to_string(&path)
                .map_err(|e| format!("LINGO_XR_SCRIPT={path}: cannot read the pose script: {e}"))?;
            Script::parse(&text, &path).map_err(|e| e.0)
        }
    }
}

fn headless_offered() -> bool {
    std::env::var_os("LINGO_XR_NO_HEADLESS").is_none()
}

/// Writes `text` NUL-terminated into a fixed C string buffer, truncating to fit.
fn put_cstr(dst: &mut [c_char], text: &str) {
    let n = text.len().min(dst.len().saturating_sub(1));
    for (d, b) in dst.iter_mut().zip(text.as_bytes()[..n].iter()) {
        *d = *b as c_char;
    }
    if let Some(end) = dst.get_mut(n) {
        *end = 0;
    }
}

fn name_of(ext: &[u8]) -> &str {
    std::str::from_utf8(ext).unwrap_or("").trim_end_matches('\0')
}

/// The loader's negotiation entry point, named in the runtime manifest's library.
///
/// # Safety
/// Both pointers must be null or point at the structs the loader documents.
#[unsafe(no_mangle)]
pub unsafe extern "system" fn xrNegotiateLoaderRuntimeInterface(
    loader_info: *const xr::NegotiateLoaderInfo,
    runtime_request: *mut xr::NegotiateRuntimeRequest,
) -> xr::Result {
    if loader_info.is_null() || runtime_request.is_null() {
        return xr::Result::ERROR_INITIALIZATION_FAILED;
    }
    // SAFETY: checked non-null; the loader passes valid structs it owns for this call.
    let (info, req) = unsafe { (&*loader_info, &mut *runtime_request) };
    if info.struct_type != xr::LoaderInterfaceStructs::LOADER_INFO
        || info.struct_version != xr::NegotiateLoaderInfo::VERSION
        || info.struct_size != std::mem::size_of::<xr::NegotiateLoaderInfo>()
        || req.struct_type != xr::LoaderInterfaceStructs::RUNTIME_REQUEST
        || req.struct_version != xr::NegotiateRuntimeRequest::VERSION
        || req.struct_size != std::mem::size_of::<xr::NegotiateRuntimeRequest>()
        || info.min_interface_version > 1
        || info.max_interface_version < 1
        || info.max_api_version.major() < 1
    {
        return xr::Result::ERROR_INITIALIZATION_FAILED;
    }
    req.runtime_interface_version = 1;
    // We implement OpenXR 1.0: claim the loader's own 1.0 patch level, or 1.0.0 under a 1.1+
    // loader (which accepts 1.0 runtimes).
    req.runtime_api_version = if info.max_api_version.minor() == 0 {
        info.max_api_version
    } else {
        xr::Version::new(1, 0, 0)
    };
    req.get_instance_proc_addr = Some(get_instance_proc_addr);
    xr::Result::SUCCESS
}

macro_rules! entry {
    ($ty:ty, $f:expr) => {{
        let f: $ty = $f;
        // SAFETY: every OpenXR function pointer is returned type-erased as PFN_xrVoidFunction;
        // the caller casts it back to `$ty` by name, which is the type checked here.
        Some(unsafe { std::mem::transmute::<$ty, xr::pfn::VoidFunction>(f) })
    }};
}

/// Declares a typed stub per unimplemented core function, and the lookup by name.
macro_rules! unsupported {
    ($($name:ident => $stub:ident($($arg:ty),*);)*) => {
        $(
            unsafe extern "system" fn $stub($(_: $arg),*) -> xr::Result {
                xr::Result::ERROR_FUNCTION_UNSUPPORTED
            }
        )*
        /// The stub of an unimplemented OpenXR 1.0 core function. The loader and the `openxr`
        /// crate resolve every core function when an instance is created, so each must have
        /// a pointer; calling one answers `XR_ERROR_FUNCTION_UNSUPPORTED`.
        fn unsupported_core(name: &[u8]) -> Option<xr::pfn::VoidFunction> {
            $(
                if name == concat!("xr", stringify!($name)).as_bytes() {
                    return entry!(xr::pfn::$name, $stub);
                }
            )*
            None
        }
    };
}

unsupported! {
    EnumerateApiLayerProperties => enumerate_api_layer_properties(u32, *mut u32, *mut xr::ApiLayerProperties);
    EnumerateSwapchainFormats => enumerate_swapchain_formats(xr::Session, u32, *mut u32, *mut i64);
    CreateSwapchain => create_swapchain(xr::Session, *const xr::SwapchainCreateInfo, *mut xr::Swapchain);
    DestroySwapchain => destroy_swapchain(xr::Swapchain);
    EnumerateSwapchainImages => enumerate_swapchain_images(xr::Swapchain, u32, *mut u32, *mut xr::SwapchainImageBaseHeader);
    AcquireSwapchainImage => acquire_swapchain_image(xr::Swapchain, *const xr::SwapchainImageAcquireInfo, *mut u32);
    WaitSwapchainImage => wait_swapchain_image(xr::Swapchain, *const xr::SwapchainImageWaitInfo);
    ReleaseSwapchainImage => release_swapchain_image(xr::Swapchain, *const xr::SwapchainImageReleaseInfo);
    EnumerateViewConfigurations => enumerate_view_configurations(xr::Instance, xr::SystemId, u32, *mut u32, *mut xr::ViewConfigurationType);
    EnumerateEnvironmentBlendModes => enumerate_environment_blend_modes(xr::Instance, xr::SystemId, xr::ViewConfigurationType, u32, *mut u32, *mut xr::EnvironmentBlendMode);
    GetViewConfigurationProperties => get_view_configuration_properties(xr::Instance, xr::SystemId, xr::ViewConfigurationType, *mut xr::ViewConfigurationProperties);
    EnumerateViewConfigurationViews => enumerate_view_configuration_views(xr::Instance, xr::SystemId, xr::ViewConfigurationType, u32, *mut u32, *mut xr::ViewConfigurationView);
    LocateViews => locate_views(xr::Session, *const xr::ViewLocateInfo, *mut xr::ViewState, u32, *mut u32, *mut xr::View);
    ApplyHapticFeedback => apply_haptic_feedback(xr::Session, *const xr::HapticActionInfo, *const xr::HapticBaseHeader);
    StopHapticFeedback => stop_haptic_feedback(xr::Session, *const xr::HapticActionInfo);
    GetReferenceSpaceBoundsRect => get_reference_space_bounds_rect(xr::Session, xr::ReferenceSpaceType, *mut xr::Extent2Df);
    GetActionStateBoolean => get_action_state_boolean(xr::Session, *const xr::ActionStateGetInfo, *mut xr::ActionStateBoolean);
    GetActionStateFloat => get_action_state_float(xr::Session, *const xr::ActionStateGetInfo, *mut xr::ActionStateFloat);
    GetActionStateVector2f => get_action_state_vector2f(xr::Session, *const xr::ActionStateGetInfo, *mut xr::ActionStateVector2f);
    EnumerateBoundSourcesForAction => enumerate_bound_sources_for_action(xr::Session, *const xr::BoundSourcesForActionEnumerateInfo, u32, *mut u32, *mut xr::Path);
    GetInputSourceLocalizedName => get_input_source_localized_name(xr::Session, *const xr::InputSourceLocalizedNameGetInfo, u32, *mut u32, *mut c_char);
}

unsafe extern "system" fn get_instance_proc_addr(
    instance: xr::Instance,
    name: *const c_char,
    function: *mut Option<xr::pfn::VoidFunction>,
) -> xr::Result {
    if name.is_null() || function.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; the caller passes a NUL-terminated name.
    let name = unsafe { CStr::from_ptr(name) }.to_bytes();
    use xr::pfn;
    let global: Option<xr::pfn::VoidFunction> = match name {
        b"xrEnumerateInstanceExtensionProperties" => {
            entry!(
                pfn::EnumerateInstanceExtensionProperties,
                enumerate_instance_extension_properties
            )
        }
        b"xrCreateInstance" => entry!(pfn::CreateInstance, create_instance),
        b"xrGetInstanceProcAddr" => entry!(pfn::GetInstanceProcAddr, get_instance_proc_addr),
        _ => None,
    };
    let found = if global.is_some() {
        global
    } else {
        if instance == xr::Instance::NULL {
            // SAFETY: checked non-null above; the caller owns this out-slot.
            unsafe { *function = None };
            return xr::Result::ERROR_HANDLE_INVALID;
        }
        instance_function(name)
    };
    if std::env::var_os("LINGO_XR_TRACE").is_some() {
        eprintln!(
            "lingo-xr-runtime: xrGetInstanceProcAddr({}) -> {}",
            String::from_utf8_lossy(name),
            found.is_some()
        );
    }
    // SAFETY: checked non-null above; the caller owns this out-slot.
    unsafe { *function = found };
    if found.is_some() { xr::Result::SUCCESS } else { xr::Result::ERROR_FUNCTION_UNSUPPORTED }
}

/// An instance-level function by name (core, then extensions, then the unsupported stubs).
fn instance_function(name: &[u8]) -> Option<xr::pfn::VoidFunction> {
    use crate::{frames, vulkan};
    use xr::pfn;
    match name {
        b"xrDestroyInstance" => entry!(pfn::DestroyInstance, destroy_instance),
        b"xrGetInstanceProperties" => {
            entry!(pfn::GetInstanceProperties, get_instance_properties)
        }
        b"xrPollEvent" => entry!(pfn::PollEvent, poll_event),
        b"xrResultToString" => entry!(pfn::ResultToString, result_to_string),
        b"xrStructureTypeToString" => {
            entry!(pfn::StructureTypeToString, structure_type_to_string)
        }
        b"xrGetSystem" => entry!(pfn::GetSystem, get_system),
        b"xrGetSystemProperties" => entry!(pfn::GetSystemProperties, get_system_properties),
        b"xrCreateSession" => entry!(pfn::CreateSession, create_session),
        b"xrDestroySession" => entry!(pfn::DestroySession, destroy_session),
        b"xrBeginSession" => entry!(pfn::BeginSession, begin_session),
        b"xrEndSession" => entry!(pfn::EndSession, end_session),
        b"xrRequestExitSession" => entry!(pfn::RequestExitSession, request_exit_session),
        b"xrEnumerateReferenceSpaces" => {
            entry!(pfn::EnumerateReferenceSpaces, enumerate_reference_spaces)
        }
        b"xrCreateReferenceSpace" => entry!(pfn::CreateReferenceSpace, create_reference_space),
        b"xrDestroySpace" => entry!(pfn::DestroySpace, destroy_space),
        b"xrLocateSpace" => entry!(pfn::LocateSpace, locate_space),
        b"xrConvertTimespecTimeToTimeKHR" => {
            entry!(pfn::ConvertTimespecTimeToTimeKHR, convert_timespec_time_to_time)
        }
        b"xrConvertTimeToTimespecTimeKHR" => {
            entry!(pfn::ConvertTimeToTimespecTimeKHR, convert_time_to_timespec_time)
        }
        b"xrCreateActionSpace" => entry!(pfn::CreateActionSpace, create_action_space),
        b"xrWaitFrame" => entry!(pfn::WaitFrame, frames::wait_frame),
        b"xrBeginFrame" => entry!(pfn::BeginFrame, frames::begin_frame),
        b"xrEndFrame" => entry!(pfn::EndFrame, frames::end_frame),
        b"xrGetVulkanGraphicsRequirements2KHR" => {
            entry!(pfn::GetVulkanGraphicsRequirements2KHR, vulkan::get_graphics_requirements2)
        }
        b"xrCreateVulkanInstanceKHR" => {
            entry!(pfn::CreateVulkanInstanceKHR, vulkan::create_vulkan_instance)
        }
        b"xrGetVulkanGraphicsDevice2KHR" => {
            entry!(pfn::GetVulkanGraphicsDevice2KHR, vulkan::get_graphics_device2)
        }
        b"xrCreateVulkanDeviceKHR" => {
            entry!(pfn::CreateVulkanDeviceKHR, vulkan::create_vulkan_device)
        }
        _ => action_function(name).or_else(|| unsupported_core(name)),
    }
}

/// An input-system function by name (see [`crate::actions`]).
fn action_function(name: &[u8]) -> Option<xr::pfn::VoidFunction> {
    use crate::actions as a;
    use xr::pfn;
    match name {
        b"xrStringToPath" => entry!(pfn::StringToPath, a::string_to_path),
        b"xrPathToString" => entry!(pfn::PathToString, a::path_to_string),
        b"xrCreateActionSet" => entry!(pfn::CreateActionSet, a::create_action_set),
        b"xrDestroyActionSet" => entry!(pfn::DestroyActionSet, a::destroy_action_set),
        b"xrCreateAction" => entry!(pfn::CreateAction, a::create_action),
        b"xrDestroyAction" => entry!(pfn::DestroyAction, a::destroy_action),
        b"xrSuggestInteractionProfileBindings" => {
            entry!(pfn::SuggestInteractionProfileBindings, a::suggest_interaction_profile_bindings)
        }
        b"xrAttachSessionActionSets" => {
            entry!(pfn::AttachSessionActionSets, a::attach_session_action_sets)
        }
        b"xrSyncActions" => entry!(pfn::SyncActions, a::sync_actions),
        b"xrGetActionStatePose" => entry!(pfn::GetActionStatePose, a::get_action_state_pose),
        b"xrGetCurrentInteractionProfile" => {
            entry!(pfn::GetCurrentInteractionProfile, a::get_current_interaction_profile)
        }
        _ => None,
    }
}

/// The extensions we offer, as (name with NUL, spec version).
fn offered_extensions() -> Vec<(&'static [u8], u32)> {
    let mut exts = vec![(
        xr::KHR_CONVERT_TIMESPEC_TIME_EXTENSION_NAME,
        xr::KHR_convert_timespec_time_SPEC_VERSION,
    )];
    if headless_offered() {
        exts.push((xr::MND_HEADLESS_EXTENSION_NAME, xr::MND_headless_SPEC_VERSION));
    }
    if crate::vulkan::offered() {
        exts.push((xr::KHR_VULKAN_ENABLE2_EXTENSION_NAME, xr::KHR_vulkan_enable2_SPEC_VERSION));
    }
    exts
}

unsafe extern "system" fn enumerate_instance_extension_properties(
    layer_name: *const c_char,
    capacity: u32,
    count_out: *mut u32,
    properties: *mut xr::ExtensionProperties,
) -> xr::Result {
    if !layer_name.is_null() {
        return xr::Result::ERROR_API_LAYER_NOT_PRESENT;
    }
    if count_out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    let exts = offered_extensions();
    // SAFETY: checked non-null; the caller owns the count slot.
    unsafe { *count_out = exts.len() as u32 };
    if capacity == 0 {
        return xr::Result::SUCCESS;
    }
    if (capacity as usize) < exts.len() || properties.is_null() {
        return xr::Result::ERROR_SIZE_INSUFFICIENT;
    }
    for (i, (name, version)) in exts.iter().enumerate() {
        // SAFETY: the caller provides `capacity` >= exts.len() writable elements.
        let p = unsafe { &mut *properties.add(i) };
        put_cstr(&mut p.extension_name, name_of(name));
        p.extension_version = *version;
    }
    xr::Result::SUCCESS
}

unsafe extern "system" fn create_instance(
    create_info: *const xr::InstanceCreateInfo,
    instance_out: *mut xr::Instance,
) -> xr::Result {
    if create_info.is_null() || instance_out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*create_info };
    if info.ty != xr::StructureType::INSTANCE_CREATE_INFO {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    let api = info.application_info.api_version;
    if api.major() != 1 || api.minor() != 0 {
        eprintln!(
            "lingo-xr-runtime: only OpenXR 1.0 is implemented, the application asked for {api}"
        );
        return xr::Result::ERROR_API_VERSION_UNSUPPORTED;
    }
    let offered = offered_extensions();
    let (mut headless, mut timespec, mut vulkan2) = (false, false, false);
    for i in 0..info.enabled_extension_count as usize {
        if info.enabled_extension_names.is_null() {
            return xr::Result::ERROR_VALIDATION_FAILURE;
        }
        // SAFETY: the array holds `enabled_extension_count` NUL-terminated strings.
        let name = unsafe { CStr::from_ptr(*info.enabled_extension_names.add(i)) };
        let name = name.to_bytes_with_nul();
        if !offered.iter().any(|(n, _)| *n == name) {
            return xr::Result::ERROR_EXTENSION_NOT_PRESENT;
        }
        headless |= name == xr::MND_HEADLESS_EXTENSION_NAME;
        timespec |= name == xr::KHR_CONVERT_TIMESPEC_TIME_EXTENSION_NAME;
        vulkan2 |= name == xr::KHR_VULKAN_ENABLE2_EXTENSION_NAME;
    }
    let script = match load_script() {
        Ok(s) => Arc::new(s),
        Err(message) => {
            eprintln!("lingo-xr-runtime: {message}");
            return xr::Result::ERROR_INITIALIZATION_FAILED;
        }
    };
    guarded(|rt| {
        let h = rt.handle();
        rt.instances.insert(
            h,
            Inst {
                script,
                epoch_mono_ns: monotonic_ns(),
                headless,
                timespec,
                vulkan2,
                requirements_queried: false,
                vk: None,
                lost: false,
                events: VecDeque::new(),
                input: InstInput::default(),
            },
        );
        // SAFETY: checked non-null above.
        unsafe { *instance_out = xr::Instance::from_raw(h) };
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn destroy_instance(instance: xr::Instance) -> xr::Result {
    guarded(|rt| {
        let h = instance.into_raw();
        if rt.instances.remove(&h).is_none() {
            return xr::Result::ERROR_HANDLE_INVALID;
        }
        let sessions: Vec<u64> =
            rt.sessions.iter().filter(|(_, s)| s.instance == h).map(|(k, _)| *k).collect();
        for s in &sessions {
            rt.sessions.remove(s);
        }
        rt.spaces.retain(|_, sp| !sessions.contains(&sp.session));
        let sets: Vec<u64> =
            rt.action_sets.iter().filter(|(_, s)| s.instance == h).map(|(k, _)| *k).collect();
        rt.action_sets.retain(|k, _| !sets.contains(k));
        rt.actions.retain(|_, a| !sets.contains(&a.set));
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn get_instance_properties(
    instance: xr::Instance,
    properties: *mut xr::InstanceProperties,
) -> xr::Result {
    if properties.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        if !rt.instances.contains_key(&instance.into_raw()) {
            return xr::Result::ERROR_HANDLE_INVALID;
        }
        // SAFETY: checked non-null; the caller owns the struct.
        let p = unsafe { &mut *properties };
        p.runtime_version = RUNTIME_VERSION;
        put_cstr(&mut p.runtime_name, "lingo scripted test runtime");
        xr::Result::SUCCESS
    })
}

fn write_event(buffer: *mut xr::EventDataBuffer, event: &Event) {
    match *event {
        Event::State { session, state, time } => {
            let e = xr::EventDataSessionStateChanged {
                ty: xr::EventDataSessionStateChanged::TYPE,
                next: std::ptr::null(),
                session: xr::Session::from_raw(session),
                state,
                time: xr::Time::from_nanos(time),
            };
            // SAFETY: the caller checked `buffer` non-null; an XrEventDataBuffer (4016 bytes)
            // is larger than this event struct and suitably aligned for it.
            unsafe { buffer.cast::<xr::EventDataSessionStateChanged>().write(e) };
        }
        Event::LossPending { time } => {
            let e = xr::EventDataInstanceLossPending {
                ty: xr::EventDataInstanceLossPending::TYPE,
                next: std::ptr::null(),
                loss_time: xr::Time::from_nanos(time),
            };
            // SAFETY: as above.
            unsafe { buffer.cast::<xr::EventDataInstanceLossPending>().write(e) };
        }
    }
}

unsafe extern "system" fn poll_event(
    instance: xr::Instance,
    buffer: *mut xr::EventDataBuffer,
) -> xr::Result {
    if buffer.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let Some(inst) = rt.instances.get_mut(&instance.into_raw()) else {
            return xr::Result::ERROR_HANDLE_INVALID;
        };
        inst.check_loss();
        match inst.events.pop_front() {
            Some(event) => {
                write_event(buffer, &event);
                xr::Result::SUCCESS
            }
            None if inst.lost => xr::Result::ERROR_INSTANCE_LOST,
            None => xr::Result::EVENT_UNAVAILABLE,
        }
    })
}

fn write_name(buffer: *mut c_char, text: &str) {
    // SAFETY: the callers checked `buffer` non-null; both string functions take a buffer of
    // XR_MAX_RESULT_STRING_SIZE (= XR_MAX_STRUCTURE_NAME_SIZE = 64) chars.
    let dst = unsafe { std::slice::from_raw_parts_mut(buffer, xr::MAX_RESULT_STRING_SIZE) };
    put_cstr(dst, text);
}

unsafe extern "system" fn result_to_string(
    instance: xr::Instance,
    value: xr::Result,
    buffer: *mut c_char,
) -> xr::Result {
    if buffer.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        if !rt.instances.contains_key(&instance.into_raw()) {
            return xr::Result::ERROR_HANDLE_INVALID;
        }
        write_name(buffer, &format!("XR_{value:?}"));
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn structure_type_to_string(
    instance: xr::Instance,
    value: xr::StructureType,
    buffer: *mut c_char,
) -> xr::Result {
    if buffer.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        if !rt.instances.contains_key(&instance.into_raw()) {
            return xr::Result::ERROR_HANDLE_INVALID;
        }
        write_name(buffer, &format!("XR_TYPE_{value:?}"));
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn get_system(
    instance: xr::Instance,
    get_info: *const xr::SystemGetInfo,
    system_id: *mut xr::SystemId,
) -> xr::Result {
    if get_info.is_null() || system_id.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let Some(inst) = rt.instances.get(&instance.into_raw()) else {
            return xr::Result::ERROR_HANDLE_INVALID;
        };
        if inst.lost {
            return xr::Result::ERROR_INSTANCE_LOST;
        }
        // SAFETY: checked non-null; valid for the call.
        let info = unsafe { &*get_info };
        if info.form_factor != xr::FormFactor::HEAD_MOUNTED_DISPLAY {
            return xr::Result::ERROR_FORM_FACTOR_UNSUPPORTED;
        }
        // SAFETY: checked non-null.
        unsafe { *system_id = xr::SystemId::from_raw(SYSTEM_ID) };
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn get_system_properties(
    instance: xr::Instance,
    system_id: xr::SystemId,
    properties: *mut xr::SystemProperties,
) -> xr::Result {
    if properties.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        if !rt.instances.contains_key(&instance.into_raw()) {
            return xr::Result::ERROR_HANDLE_INVALID;
        }
        if system_id.into_raw() != SYSTEM_ID {
            return xr::Result::ERROR_SYSTEM_INVALID;
        }
        // SAFETY: checked non-null; the caller owns the struct.
        let p = unsafe { &mut *properties };
        p.system_id = system_id;
        p.vendor_id = 0;
        put_cstr(&mut p.system_name, "lingo scripted headset");
        p.graphics_properties = xr::SystemGraphicsProperties {
            max_swapchain_image_height: 0,
            max_swapchain_image_width: 0,
            max_layer_count: 0,
        };
        p.tracking_properties = xr::SystemTrackingProperties {
            orientation_tracking: xr::TRUE,
            position_tracking: xr::TRUE,
        };
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn create_session(
    instance: xr::Instance,
    create_info: *const xr::SessionCreateInfo,
    session_out: *mut xr::Session,
) -> xr::Result {
    if create_info.is_null() || session_out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let ih = instance.into_raw();
        let h = rt.handle();
        let Some(inst) = rt.instances.get_mut(&ih) else {
            return xr::Result::ERROR_HANDLE_INVALID;
        };
        if inst.lost {
            return xr::Result::ERROR_INSTANCE_LOST;
        }
        // SAFETY: checked non-null; valid for the call.
        let info = unsafe { &*create_info };
        if info.system_id.into_raw() != SYSTEM_ID {
            return xr::Result::ERROR_SYSTEM_INVALID;
        }
        // SAFETY: the application's create info chain, valid for the call.
        let graphics = match unsafe { crate::vulkan::check_binding(inst, info.next.cast()) } {
            Ok(g) => g,
            Err(e) => return e,
        };
        if !graphics && !inst.headless {
            eprintln!(
                "lingo-xr-runtime: a session needs XR_MND_headless or an XrGraphicsBindingVulkanKHR"
            );
            return xr::Result::ERROR_GRAPHICS_DEVICE_INVALID;
        }
        let time = inst.xr_now();
        inst.events.push_back(Event::State { session: h, state: xr::SessionState::IDLE, time });
        inst.events.push_back(Event::State { session: h, state: xr::SessionState::READY, time });
        let sess = Sess {
            instance: ih,
            state: xr::SessionState::READY,
            running: false,
            graphics,
            frame: FrameClock::default(),
            input: SessInput::default(),
        };
        rt.sessions.insert(h, sess);
        // SAFETY: checked non-null above.
        unsafe { *session_out = xr::Session::from_raw(h) };
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn destroy_session(session: xr::Session) -> xr::Result {
    guarded(|rt| {
        let h = session.into_raw();
        if rt.sessions.remove(&h).is_none() {
            return xr::Result::ERROR_HANDLE_INVALID;
        }
        rt.spaces.retain(|_, sp| sp.session != h);
        xr::Result::SUCCESS
    })
}

/// Moves a session through `states`, queueing one state event each.
pub(crate) fn transition(
    rt: &mut Runtime,
    session: u64,
    states: &[xr::SessionState],
) -> xr::Result {
    let Some(sess) = rt.sessions.get_mut(&session) else {
        return xr::Result::ERROR_HANDLE_INVALID;
    };
    let Some(inst) = rt.instances.get_mut(&sess.instance) else {
        return xr::Result::ERROR_HANDLE_INVALID;
    };
    let time = inst.xr_now();
    for &state in states {
        inst.events.push_back(Event::State { session, state, time });
        sess.state = state;
    }
    xr::Result::SUCCESS
}

/// The session and whether its instance is lost, or the error to return.
pub(crate) fn session_of(rt: &mut Runtime, session: u64) -> Result<&mut Sess, xr::Result> {
    let lost = match rt.sessions.get(&session) {
        None => return Err(xr::Result::ERROR_HANDLE_INVALID),
        Some(s) => match rt.instances.get_mut(&s.instance) {
            None => return Err(xr::Result::ERROR_HANDLE_INVALID),
            Some(inst) => {
                inst.check_loss();
                inst.lost
            }
        },
    };
    if lost {
        return Err(xr::Result::ERROR_INSTANCE_LOST);
    }
    rt.sessions.get_mut(&session).ok_or(xr::Result::ERROR_HANDLE_INVALID)
}

unsafe extern "system" fn begin_session(
    session: xr::Session,
    begin_info: *const xr::SessionBeginInfo,
) -> xr::Result {
    if begin_info.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let h = session.into_raw();
        let sess = match session_of(rt, h) {
            Ok(s) => s,
            Err(e) => return e,
        };
        if sess.running {
            return xr::Result::ERROR_SESSION_RUNNING;
        }
        if sess.state != xr::SessionState::READY {
            return xr::Result::ERROR_SESSION_NOT_READY;
        }
        sess.running = true;
        if sess.graphics {
            // Focus comes with the first ended frame (see `frames`).
            return xr::Result::SUCCESS;
        }
        use xr::SessionState as S;
        transition(rt, h, &[S::SYNCHRONIZED, S::VISIBLE, S::FOCUSED])
    })
}

unsafe extern "system" fn request_exit_session(session: xr::Session) -> xr::Result {
    guarded(|rt| {
        let h = session.into_raw();
        let sess = match session_of(rt, h) {
            Ok(s) => s,
            Err(e) => return e,
        };
        if !sess.running {
            return xr::Result::ERROR_SESSION_NOT_RUNNING;
        }
        use xr::SessionState as S;
        transition(rt, h, &[S::VISIBLE, S::SYNCHRONIZED, S::STOPPING])
    })
}

unsafe extern "system" fn end_session(session: xr::Session) -> xr::Result {
    guarded(|rt| {
        let h = session.into_raw();
        let sess = match session_of(rt, h) {
            Ok(s) => s,
            Err(e) => return e,
        };
        if !sess.running {
            return xr::Result::ERROR_SESSION_NOT_RUNNING;
        }
        if sess.state != xr::SessionState::STOPPING {
            return xr::Result::ERROR_SESSION_NOT_STOPPING;
        }
        sess.running = false;
        use xr::SessionState as S;
        transition(rt, h, &[S::IDLE, S::EXITING])
    })
}

const SPACES: [xr::ReferenceSpaceType; 3] =
    [xr::ReferenceSpaceType::VIEW, xr::ReferenceSpaceType::LOCAL, xr::ReferenceSpaceType::STAGE];

unsafe extern "system" fn enumerate_reference_spaces(
    session: xr::Session,
    capacity: u32,
    count_out: *mut u32,
    spaces: *mut xr::ReferenceSpaceType,
) -> xr::Result {
    if count_out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        if let Err(e) = session_of(rt, session.into_raw()) {
            return e;
        }
        // SAFETY: checked non-null.
        unsafe { *count_out = SPACES.len() as u32 };
        if capacity == 0 {
            return xr::Result::SUCCESS;
        }
        if (capacity as usize) < SPACES.len() || spaces.is_null() {
            return xr::Result::ERROR_SIZE_INSUFFICIENT;
        }
        for (i, s) in SPACES.iter().enumerate() {
            // SAFETY: the caller provides `capacity` >= 3 writable elements.
            unsafe { spaces.add(i).write(*s) };
        }
        xr::Result::SUCCESS
    })
}

fn pose_of(p: &xr::Posef) -> Option<Pose> {
    let q = [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w].map(f64::from);
    let t = [p.position.x, p.position.y, p.position.z].map(f64::from);
    let n2: f64 = q.iter().map(|c| c * c).sum();
    (q.iter().chain(t.iter()).all(|c| c.is_finite()) && (n2 - 1.0).abs() < 1e-3)
        .then_some(Pose { q, t })
}

unsafe extern "system" fn create_reference_space(
    session: xr::Session,
    create_info: *const xr::ReferenceSpaceCreateInfo,
    space_out: *mut xr::Space,
) -> xr::Result {
    if create_info.is_null() || space_out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let sh = session.into_raw();
        if let Err(e) = session_of(rt, sh) {
            return e;
        }
        // SAFETY: checked non-null; valid for the call.
        let info = unsafe { &*create_info };
        if !SPACES.contains(&info.reference_space_type) {
            return xr::Result::ERROR_REFERENCE_SPACE_UNSUPPORTED;
        }
        let Some(offset) = pose_of(&info.pose_in_reference_space) else {
            return xr::Result::ERROR_POSE_INVALID;
        };
        let h = rt.handle();
        let kind = SpaceKind::Reference(info.reference_space_type);
        rt.spaces.insert(h, Space { session: sh, kind, offset });
        // SAFETY: checked non-null above.
        unsafe { *space_out = xr::Space::from_raw(h) };
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn create_action_space(
    session: xr::Session,
    create_info: *const xr::ActionSpaceCreateInfo,
    space_out: *mut xr::Space,
) -> xr::Result {
    if create_info.is_null() || space_out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let sh = session.into_raw();
        // SAFETY: checked non-null; valid for the call.
        let info = unsafe { &*create_info };
        let followed = match crate::actions::action_space(rt, sh, info) {
            Ok(a) => a,
            Err(e) => return e,
        };
        let Some(offset) = pose_of(&info.pose_in_action_space) else {
            return xr::Result::ERROR_POSE_INVALID;
        };
        let h = rt.handle();
        rt.spaces.insert(h, Space { session: sh, kind: SpaceKind::Action(followed), offset });
        // SAFETY: checked non-null above.
        unsafe { *space_out = xr::Space::from_raw(h) };
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn destroy_space(space: xr::Space) -> xr::Result {
    guarded(|rt| {
        if rt.spaces.remove(&space.into_raw()).is_none() {
            return xr::Result::ERROR_HANDLE_INVALID;
        }
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn locate_space(
    space: xr::Space,
    base_space: xr::Space,
    time: xr::Time,
    location: *mut xr::SpaceLocation,
) -> xr::Result {
    if location.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let (Some(a), Some(b)) =
            (rt.spaces.get(&space.into_raw()), rt.spaces.get(&base_space.into_raw()))
        else {
            return xr::Result::ERROR_HANDLE_INVALID;
        };
        let (a_kind, a_off, b_kind, b_off, session) =
            (a.kind, a.offset, b.kind, b.offset, a.session);
        if b.session != session {
            return xr::Result::ERROR_VALIDATION_FAILURE;
        }
        if let Err(e) = session_of(rt, session) {
            return e;
        }
        let t = time.as_nanos();
        if t <= 0 {
            return xr::Result::ERROR_TIME_INVALID;
        }
        let (Some(sess), Some(inst)) = (
            rt.sessions.get(&session),
            rt.sessions.get(&session).and_then(|s| rt.instances.get(&s.instance)),
        ) else {
            return xr::Result::ERROR_HANDLE_INVALID;
        };
        let (a_ref, a_flags) = origin_in_stage(sess, inst, a_kind, t);
        let (b_ref, b_flags) = origin_in_stage(sess, inst, b_kind, t);
        let rel = b_ref.compose(&b_off).inverse().compose(&a_ref.compose(&a_off));
        // SAFETY: checked non-null; the caller owns the struct and its `next` chain.
        let loc = unsafe { &mut *location };
        loc.location_flags = xr::SpaceLocationFlags::from_raw(a_flags & b_flags);
        loc.pose = xr::Posef {
            orientation: xr::Quaternionf {
                x: rel.q[0] as f32,
                y: rel.q[1] as f32,
                z: rel.q[2] as f32,
                w: rel.q[3] as f32,
            },
            position: xr::Vector3f { x: rel.t[0] as f32, y: rel.t[1] as f32, z: rel.t[2] as f32 },
        };
        // Velocities are not scripted: say so in a chained XrSpaceVelocity.
        let mut next = loc.next.cast::<xr::BaseOutStructure>();
        while !next.is_null() {
            // SAFETY: the chain holds valid output structs, each starting with ty/next.
            let base = unsafe { &mut *next };
            if base.ty == xr::StructureType::SPACE_VELOCITY {
                // SAFETY: `ty` says this is an XrSpaceVelocity.
                let v = unsafe { &mut *next.cast::<xr::SpaceVelocity>() };
                v.velocity_flags = xr::SpaceVelocityFlags::EMPTY;
            }
            next = base.next;
        }
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn convert_timespec_time_to_time(
    instance: xr::Instance,
    timespec_time: *const libc::timespec,
    time: *mut xr::Time,
) -> xr::Result {
    if timespec_time.is_null() || time.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let Some(inst) = rt.instances.get_mut(&instance.into_raw()) else {
            return xr::Result::ERROR_HANDLE_INVALID;
        };
        if !inst.timespec {
            return xr::Result::ERROR_FUNCTION_UNSUPPORTED;
        }
        inst.check_loss();
        if inst.lost {
            return xr::Result::ERROR_INSTANCE_LOST;
        }
        // SAFETY: checked non-null; valid for the call.
        let mono = timespec_ns(unsafe { &*timespec_time });
        let t = inst.xr_time_of_mono(mono);
        if t <= 0 {
            return xr::Result::ERROR_TIME_INVALID;
        }
        // SAFETY: checked non-null.
        unsafe { *time = xr::Time::from_nanos(t) };
        xr::Result::SUCCESS
    })
}

unsafe extern "system" fn convert_time_to_timespec_time(
    instance: xr::Instance,
    time: xr::Time,
    timespec_time: *mut libc::timespec,
) -> xr::Result {
    if timespec_time.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let Some(inst) = rt.instances.get_mut(&instance.into_raw()) else {
            return xr::Result::ERROR_HANDLE_INVALID;
        };
        if !inst.timespec {
            return xr::Result::ERROR_FUNCTION_UNSUPPORTED;
        }
        inst.check_loss();
        if inst.lost {
            return xr::Result::ERROR_INSTANCE_LOST;
        }
        if time.as_nanos() <= 0 {
            return xr::Result::ERROR_TIME_INVALID;
        }
        let mono = time.as_nanos() - inst.script.xr_time_base_ns + inst.epoch_mono_ns;
        if mono < 0 {
            return xr::Result::ERROR_TIME_INVALID;
        }
        let ts = libc::timespec {
            tv_sec: (mono / 1_000_000_000) as libc::time_t,
            tv_nsec: (mono % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: checked non-null.
        unsafe { *timespec_time = ts };
        xr::Result::SUCCESS
    })
}
