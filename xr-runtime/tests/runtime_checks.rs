//! The runtime's own checks, called directly (no loader): a session bound to Vulkan handles it
//! did not make, or created before the graphics requirements were asked, is refused; the
//! frame functions enforce wait → begin → end with the predicted display time, no layers and
//! an opaque blend, on a 90 Hz grid. (That a bound session is focused only once frames end is
//! checked through the loader on lavapipe, by capture's `openxr_vulkan`.)

#![allow(unsafe_code)]

use std::ffi::{CStr, c_char};

use lingo_xr_runtime::ffi::xrNegotiateLoaderRuntimeInterface;
use openxr_sys as xr;
use xr::{Handle as _, pfn};

/// The runtime's `xrGetInstanceProcAddr`, from the loader negotiation.
fn negotiate() -> pfn::GetInstanceProcAddr {
    let info = xr::NegotiateLoaderInfo {
        struct_type: xr::LoaderInterfaceStructs::LOADER_INFO,
        struct_version: xr::NegotiateLoaderInfo::VERSION,
        struct_size: std::mem::size_of::<xr::NegotiateLoaderInfo>(),
        min_interface_version: 1,
        max_interface_version: 1,
        min_api_version: xr::Version::new(1, 0, 0),
        max_api_version: xr::Version::new(1, 0, 34),
    };
    let mut req = xr::NegotiateRuntimeRequest {
        struct_type: xr::LoaderInterfaceStructs::RUNTIME_REQUEST,
        struct_version: xr::NegotiateRuntimeRequest::VERSION,
        struct_size: std::mem::size_of::<xr::NegotiateRuntimeRequest>(),
        runtime_interface_version: 0,
        runtime_api_version: xr::Version::new(0, 0, 0),
        get_instance_proc_addr: None,
    };
    // SAFETY: both structs are valid and live across the call.
    let r = unsafe { xrNegotiateLoaderRuntimeInterface(&info, &mut req) };
    assert_eq!(r, xr::Result::SUCCESS);
    req.get_instance_proc_addr.expect("xrGetInstanceProcAddr")
}

/// Looks a function up by name and casts it to `F` (the caller names the matching type).
fn lookup<F: Copy>(gipa: pfn::GetInstanceProcAddr, instance: xr::Instance, name: &CStr) -> F {
    let mut f: Option<pfn::VoidFunction> = None;
    // SAFETY: the runtime's lookup with a NUL-terminated name and a writable slot.
    let r = unsafe { gipa(instance, name.as_ptr(), &mut f) };
    assert_eq!(r, xr::Result::SUCCESS, "{name:?}");
    let f = f.expect("function pointer");
    assert_eq!(std::mem::size_of::<F>(), std::mem::size_of::<pfn::VoidFunction>());
    // SAFETY: function pointers are all pointer-sized; each caller names the PFN type of
    // `name`, as the OpenXR lookup contract requires.
    unsafe { std::mem::transmute_copy(&f) }
}

fn create_instance(gipa: pfn::GetInstanceProcAddr, exts: &[&CStr]) -> xr::Instance {
    let create: pfn::CreateInstance = lookup(gipa, xr::Instance::NULL, c"xrCreateInstance");
    let names: Vec<*const c_char> = exts.iter().map(|e| e.as_ptr()).collect();
    let mut app = xr::ApplicationInfo {
        application_name: [0; xr::MAX_APPLICATION_NAME_SIZE],
        application_version: 1,
        engine_name: [0; xr::MAX_ENGINE_NAME_SIZE],
        engine_version: 1,
        api_version: xr::Version::new(1, 0, 0),
    };
    app.application_name[0] = b't' as c_char;
    let info = xr::InstanceCreateInfo {
        ty: xr::InstanceCreateInfo::TYPE,
        next: std::ptr::null(),
        create_flags: xr::InstanceCreateFlags::EMPTY,
        application_info: app,
        enabled_api_layer_count: 0,
        enabled_api_layer_names: std::ptr::null(),
        enabled_extension_count: names.len() as u32,
        enabled_extension_names: names.as_ptr(),
    };
    let mut instance = xr::Instance::NULL;
    // SAFETY: `info` and the names live across the call.
    assert_eq!(unsafe { create(&info, &mut instance) }, xr::Result::SUCCESS);
    instance
}

/// `xrCreateSession` with `next` as the create info's chain.
fn create_session(
    gipa: pfn::GetInstanceProcAddr,
    instance: xr::Instance,
    next: *const std::ffi::c_void,
) -> Result<xr::Session, xr::Result> {
    let create: pfn::CreateSession = lookup(gipa, instance, c"xrCreateSession");
    let info = xr::SessionCreateInfo {
        ty: xr::SessionCreateInfo::TYPE,
        next,
        create_flags: xr::SessionCreateFlags::EMPTY,
        system_id: xr::SystemId::from_raw(1),
    };
    let mut session = xr::Session::NULL;
    // SAFETY: `info` (and its chain, the caller's) live across the call.
    let r = unsafe { create(instance, &info, &mut session) };
    if r == xr::Result::SUCCESS { Ok(session) } else { Err(r) }
}

fn fake_binding() -> xr::GraphicsBindingVulkanKHR {
    xr::GraphicsBindingVulkanKHR {
        ty: xr::GraphicsBindingVulkanKHR::TYPE,
        next: std::ptr::null(),
        instance: 0x1000 as xr::platform::VkInstance,
        physical_device: 0x2000 as xr::platform::VkPhysicalDevice,
        device: 0x3000 as xr::platform::VkDevice,
        queue_family_index: 0,
        queue_index: 0,
    }
}

/// The session states queued so far.
fn states(gipa: pfn::GetInstanceProcAddr, instance: xr::Instance) -> Vec<xr::SessionState> {
    let poll: pfn::PollEvent = lookup(gipa, instance, c"xrPollEvent");
    let mut out = Vec::new();
    loop {
        let mut buf = xr::EventDataBuffer {
            ty: xr::EventDataBuffer::TYPE,
            next: std::ptr::null(),
            varying: [0; 4000],
        };
        // SAFETY: a writable event buffer of the documented size.
        if unsafe { poll(instance, &mut buf) } != xr::Result::SUCCESS {
            return out;
        }
        if buf.ty == xr::StructureType::EVENT_DATA_SESSION_STATE_CHANGED {
            // SAFETY: `ty` says the buffer holds this event.
            let e = unsafe { &*(&raw const buf).cast::<xr::EventDataSessionStateChanged>() };
            out.push(e.state);
        }
    }
}

/// The Vulkan binding checks of `xrCreateSession`.
fn check_bindings(gipa: pfn::GetInstanceProcAddr) {
    let instance =
        create_instance(gipa, &[c"XR_KHR_vulkan_enable2", c"XR_KHR_convert_timespec_time"]);
    let binding = fake_binding();
    let chain = (&raw const binding).cast();
    // No headless, no binding: refused. A binding before the requirements: refused.
    let no_device = Err(xr::Result::ERROR_GRAPHICS_DEVICE_INVALID);
    assert_eq!(create_session(gipa, instance, std::ptr::null()), no_device);
    let missing = Err(xr::Result::ERROR_GRAPHICS_REQUIREMENTS_CALL_MISSING);
    assert_eq!(create_session(gipa, instance, chain), missing);
    // After the requirements, a binding naming handles the runtime did not make: refused.
    let reqs_fn: pfn::GetVulkanGraphicsRequirements2KHR =
        lookup(gipa, instance, c"xrGetVulkanGraphicsRequirements2KHR");
    let mut reqs = xr::GraphicsRequirementsVulkanKHR {
        ty: xr::GraphicsRequirementsVulkanKHR::TYPE,
        next: std::ptr::null_mut(),
        min_api_version_supported: xr::Version::new(0, 0, 0),
        max_api_version_supported: xr::Version::new(0, 0, 0),
    };
    // SAFETY: a writable requirements struct.
    let r = unsafe { reqs_fn(instance, xr::SystemId::from_raw(1), &mut reqs) };
    assert_eq!(r, xr::Result::SUCCESS);
    assert_eq!(reqs.min_api_version_supported.major(), 1);
    assert!(reqs.max_api_version_supported.minor() >= 1);
    assert_eq!(create_session(gipa, instance, chain), no_device);
    let destroy: pfn::DestroyInstance = lookup(gipa, instance, c"xrDestroyInstance");
    // SAFETY: our instance, not used afterwards.
    assert_eq!(unsafe { destroy(instance) }, xr::Result::SUCCESS);
}

/// The frame functions of one session, looked up once.
struct FrameFns {
    session: xr::Session,
    wait: pfn::WaitFrame,
    begin: pfn::BeginFrame,
    end: pfn::EndFrame,
}

impl FrameFns {
    fn wait(&self) -> Result<xr::FrameState, xr::Result> {
        let mut state = xr::FrameState {
            ty: xr::FrameState::TYPE,
            next: std::ptr::null_mut(),
            predicted_display_time: xr::Time::from_nanos(0),
            predicted_display_period: xr::Duration::from_nanos(0),
            should_render: xr::FALSE,
        };
        // SAFETY: a valid session and a writable frame state.
        let r = unsafe { (self.wait)(self.session, std::ptr::null(), &mut state) };
        if r == xr::Result::SUCCESS { Ok(state) } else { Err(r) }
    }

    fn begin(&self) -> xr::Result {
        // SAFETY: a valid session; a null begin info is allowed by our runtime.
        unsafe { (self.begin)(self.session, std::ptr::null()) }
    }

    fn end(&self, time: i64, blend: xr::EnvironmentBlendMode) -> xr::Result {
        let info = xr::FrameEndInfo {
            ty: xr::FrameEndInfo::TYPE,
            next: std::ptr::null(),
            display_time: xr::Time::from_nanos(time),
            environment_blend_mode: blend,
            layer_count: 0,
            layers: std::ptr::null(),
        };
        // SAFETY: a valid session and end info.
        unsafe { (self.end)(self.session, &info) }
    }
}

#[test]
fn bindings_and_frame_calls_are_checked() {
    let gipa = negotiate();
    check_bindings(gipa);

    // The frame calls, on a headless session.
    let instance = create_instance(gipa, &[c"XR_MND_headless", c"XR_KHR_convert_timespec_time"]);
    let session = create_session(gipa, instance, std::ptr::null()).expect("headless session");
    let f = FrameFns {
        session,
        wait: lookup(gipa, instance, c"xrWaitFrame"),
        begin: lookup(gipa, instance, c"xrBeginFrame"),
        end: lookup(gipa, instance, c"xrEndFrame"),
    };
    assert_eq!(f.wait().err(), Some(xr::Result::ERROR_SESSION_NOT_RUNNING));
    let begin_session: pfn::BeginSession = lookup(gipa, instance, c"xrBeginSession");
    let begin_info = xr::SessionBeginInfo {
        ty: xr::SessionBeginInfo::TYPE,
        next: std::ptr::null(),
        primary_view_configuration_type: xr::ViewConfigurationType::PRIMARY_STEREO,
    };
    // SAFETY: a valid session and begin info.
    assert_eq!(unsafe { begin_session(session, &begin_info) }, xr::Result::SUCCESS);
    assert_eq!(f.begin(), xr::Result::ERROR_CALL_ORDER_INVALID, "begin before any wait");
    let opaque = xr::EnvironmentBlendMode::OPAQUE;
    let mut times = Vec::new();
    let mut period = 0;
    for _ in 0..3 {
        let s = f.wait().expect("wait");
        assert_eq!(f.begin(), xr::Result::SUCCESS);
        let t = s.predicted_display_time.as_nanos();
        assert_eq!(f.end(t + 1, opaque), xr::Result::ERROR_TIME_INVALID, "not a predicted time");
        assert_eq!(f.end(t, opaque), xr::Result::ERROR_CALL_ORDER_INVALID, "frame consumed");
        let s = f.wait().expect("wait");
        assert_eq!(f.begin(), xr::Result::SUCCESS);
        let t = s.predicted_display_time.as_nanos();
        let additive = xr::EnvironmentBlendMode::ADDITIVE;
        assert_eq!(f.end(t, additive), xr::Result::ERROR_ENVIRONMENT_BLEND_MODE_UNSUPPORTED);
        let s = f.wait().expect("wait");
        assert_eq!(f.begin(), xr::Result::SUCCESS);
        let t = s.predicted_display_time.as_nanos();
        assert_eq!(f.end(t, opaque), xr::Result::SUCCESS);
        times.push(t);
        period = s.predicted_display_period.as_nanos();
    }
    // Display times: strictly increasing, on the 90 Hz grid.
    assert_eq!(period, 11_111_111);
    assert!(times.windows(2).all(|w| w[1] > w[0] && (w[1] - w[0]) % period == 0), "{times:?}");
    // A headless session is focused at begin, not waiting for frames.
    use xr::SessionState as S;
    let seen = states(gipa, instance);
    assert_eq!(seen, [S::IDLE, S::READY, S::SYNCHRONIZED, S::VISIBLE, S::FOCUSED]);
}
