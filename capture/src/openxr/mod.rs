//! The OpenXR headset source (feature `openxr`): the VIEW pose located in STAGE space at the
//! runtime's current time, at a fixed rate (90 Hz by default), through the Khronos loader
//! loaded at run time (`libopenxr_loader.so.1`, Debian `libopenxr-loader1`).
//!
//! - The instance enables `XR_MND_headless` (no graphics, no frame loop) and
//!   `XR_KHR_convert_timespec_time`. A runtime without headless cannot give us a session
//!   (a graphics binding would be needed, which the capture daemon does not create), so
//!   connecting then fails with an error that says so and names runtimes that offer it.
//! - Each tick reads `CLOCK_MONOTONIC`, converts it to `XrTime`
//!   (`xrConvertTimespecTimeToTimeKHR`, not `xrWaitFrame`, which misbehaves headless) and
//!   locates VIEW in STAGE (LOCAL is created too and its origin in STAGE is reported once).
//!   The sample's capture time is that `XrTime` converted back to the monotonic clock and
//!   shifted onto the daemon's [`HostClock`].
//! - Tracking-flag changes and session states become events (`note`s naming the source).
//!   `XrEventDataInstanceLossPending`, `XR_ERROR_INSTANCE_LOST` or a session that the runtime
//!   stops give a [`SourceError::Disconnected`], so the runner records a source-down event and
//!   reconnects with backoff.
//!
//! This is an FFI module: the time conversions are raw extension function pointers.

#![allow(unsafe_code)]

use std::time::{Duration, Instant};

use lingo_schemas::{EventKind, HeadsetSample, LocationFlags, SourceInfo, SourceKind};
use openxr as xr;

use crate::clock::HostClock;
use crate::source::{HeadsetSource, SourceError};

/// The loader's file name (the Debian package `libopenxr-loader1` installs it).
pub const LOADER_LIB: &str = "libopenxr_loader.so.1";

/// How the OpenXR source runs.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenXrConfig {
    /// Source name in the manifest and events.
    pub name: String,
    /// Sampling rate, Hz (90 by default).
    pub rate_hz: f64,
    /// The loader library to open; `None` opens [`LOADER_LIB`] from the library path.
    pub loader_path: Option<std::path::PathBuf>,
    /// How long `connect` waits for the session to become READY.
    pub ready_timeout: Duration,
}

impl Default for OpenXrConfig {
    fn default() -> Self {
        OpenXrConfig {
            name: "headset".into(),
            rate_hz: 90.0,
            loader_path: None,
            ready_timeout: Duration::from_secs(5),
        }
    }
}

/// The text a user sees when the loader finds no runtime (the loader itself only prints
/// "loader was unable to find or load a runtime").
pub const NO_RUNTIME_HELP: &str = "the OpenXR loader found no runtime. Point XR_RUNTIME_JSON at a \
runtime manifest (for tests: `cargo build --release -p lingo-xr-runtime` and use \
xr-runtime/lingo_xr_runtime.json), or install and start one (e.g. Monado: \
`XRT_COMPOSITOR_NULL=1 monado-service`) so that ~/.config/openxr/1/active_runtime.json or \
/etc/xdg/openxr/1/active_runtime.json names it";

/// The live objects of one connection, dropped spaces first, instance and loader last.
struct Connection {
    view: xr::Space,
    stage: xr::Space,
    _local: xr::Space,
    session: xr::Session<xr::Headless>,
    _frames: (xr::FrameWaiter, xr::FrameStream<xr::Headless>),
    timespec: xr::raw::ConvertTimespecTimeKHR,
    instance: xr::Instance,
    running: bool,
}

/// The OpenXR headset source (see the module docs).
pub struct OpenXrHeadset {
    cfg: OpenXrConfig,
    entry: Option<xr::Entry>,
    conn: Option<Connection>,
    events: Vec<EventKind>,
    last_flags: Option<u64>,
    next_tick: Option<Instant>,
    /// `CLOCK_MONOTONIC` ns minus host-clock ns, measured at connect.
    mono_minus_host_ns: i64,
}

impl std::fmt::Debug for OpenXrHeadset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenXrHeadset")
            .field("cfg", &self.cfg)
            .field("connected", &self.conn.is_some())
            .finish()
    }
}

/// `CLOCK_MONOTONIC` now.
fn monotonic_timespec() -> libc::timespec {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts
}

fn timespec_ns(ts: &libc::timespec) -> i64 {
    ts.tv_sec.saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec)
}

/// Names the set and cleared bits of a location-flags change, for events.
pub fn describe_flags(bits: u64) -> String {
    let f = LocationFlags::from_bits(bits);
    let word = |b: bool| if b { "yes" } else { "no" };
    format!(
        "{bits:#x} (orientation valid {}, tracked {}; position valid {}, tracked {})",
        word(f.orientation_valid),
        word(f.orientation_tracked),
        word(f.position_valid),
        word(f.position_tracked)
    )
}

/// Whether the runtime is gone (reconnect) rather than the call being wrong.
fn is_lost(r: xr::sys::Result) -> bool {
    matches!(
        r,
        xr::sys::Result::ERROR_INSTANCE_LOST
            | xr::sys::Result::ERROR_SESSION_LOST
            | xr::sys::Result::ERROR_RUNTIME_FAILURE
            | xr::sys::Result::ERROR_RUNTIME_UNAVAILABLE
    )
}

/// Creates the instance (OpenXR 1.0, headless + timespec extensions) and loads its function
/// tables. Unlike `Entry::create_instance`, a failure after the runtime created the instance
/// destroys it again: the loader allows one instance per process, so a leaked one would make
/// every reconnect fail with `XR_ERROR_LIMIT_REACHED`.
fn create_instance(
    entry: &xr::Entry,
    exts: &xr::ExtensionSet,
) -> Result<xr::Instance, xr::sys::Result> {
    use xr::sys::Handle as _;
    let names = [c"XR_MND_headless", c"XR_KHR_convert_timespec_time"];
    let ptrs: Vec<*const std::ffi::c_char> = names.iter().map(|n| n.as_ptr()).collect();
    let mut app = xr::sys::ApplicationInfo {
        application_name: [0; xr::sys::MAX_APPLICATION_NAME_SIZE],
        application_version: 1,
        engine_name: [0; xr::sys::MAX_ENGINE_NAME_SIZE],
        engine_version: 1,
        api_version: xr::Version::new(1, 0, 0),
    };
    for (dst, src) in
        [(&mut app.application_name[..], "lingo-capture"), (&mut app.engine_name[..], "lingo")]
    {
        for (d, b) in dst.iter_mut().zip(src.bytes()) {
            *d = b as std::ffi::c_char;
        }
    }
    let info = xr::sys::InstanceCreateInfo {
        ty: xr::sys::InstanceCreateInfo::TYPE,
        next: std::ptr::null(),
        create_flags: xr::sys::InstanceCreateFlags::EMPTY,
        application_info: app,
        enabled_api_layer_count: 0,
        enabled_api_layer_names: std::ptr::null(),
        enabled_extension_count: ptrs.len() as u32,
        enabled_extension_names: ptrs.as_ptr(),
    };
    let mut handle = xr::sys::Instance::NULL;
    // SAFETY: `info` and the strings it points at live across the call; `handle` is writable.
    let r = unsafe { (entry.fp().create_instance)(&info, &mut handle) };
    if r.into_raw() < 0 {
        return Err(r);
    }
    // SAFETY: `handle` is the valid instance just created with exactly `exts` enabled.
    let loaded = unsafe {
        xr::InstanceExtensions::load(entry, handle, exts)
            .and_then(|e| xr::Instance::from_raw(entry.clone(), handle, e))
    };
    loaded.inspect_err(|_| {
        let mut f: Option<xr::sys::pfn::VoidFunction> = None;
        // SAFETY: the loader's xrGetInstanceProcAddr with a valid handle and a C string name.
        let got = unsafe {
            (entry.fp().get_instance_proc_addr)(handle, c"xrDestroyInstance".as_ptr(), &mut f)
        };
        if let (true, Some(f)) = (got.into_raw() >= 0, f) {
            // SAFETY: the pointer was returned for xrDestroyInstance, so it has that signature;
            // `handle` is valid and no object owns it (the wrapper was never built).
            unsafe {
                let destroy: xr::sys::pfn::DestroyInstance = std::mem::transmute(f);
                destroy(handle);
            }
        }
    })
}

impl OpenXrHeadset {
    /// A source that connects on the first [`HeadsetSource::connect`].
    pub fn new(cfg: OpenXrConfig) -> OpenXrHeadset {
        OpenXrHeadset {
            cfg,
            entry: None,
            conn: None,
            events: Vec::new(),
            last_flags: None,
            next_tick: None,
            mono_minus_host_ns: 0,
        }
    }

    fn down(&self, reason: impl Into<String>) -> SourceError {
        SourceError::Disconnected { source_name: self.cfg.name.clone(), reason: reason.into() }
    }

    fn bad(&self, message: impl Into<String>) -> SourceError {
        SourceError::BadInput { source_name: self.cfg.name.clone(), message: message.into() }
    }

    fn note(&mut self, text: String) {
        tracing::info!(source = %self.cfg.name, "{text}");
        self.events.push(EventKind::Note { text: format!("{}: {text}", self.cfg.name) });
    }

    fn entry(&mut self) -> Result<xr::Entry, SourceError> {
        if let Some(e) = &self.entry {
            return Ok(e.clone());
        }
        let path = self.cfg.loader_path.clone().unwrap_or_else(|| LOADER_LIB.into());
        // SAFETY: the library is the Khronos OpenXR loader (by name or configured path), which
        // defines every core entry point the crate resolves.
        let entry = unsafe { xr::Entry::load_from(&path, &()) }.map_err(|e| {
            self.bad(format!(
                "cannot load the OpenXR loader {}: {e}; install it (Debian: apt-get install \
                 libopenxr-loader1)",
                path.display()
            ))
        })?;
        self.entry = Some(entry.clone());
        Ok(entry)
    }

    fn open(&mut self) -> Result<Connection, SourceError> {
        let entry = self.entry()?;
        let available = entry.enumerate_extensions().map_err(|e| {
            if e == xr::sys::Result::ERROR_RUNTIME_UNAVAILABLE
                || e == xr::sys::Result::ERROR_RUNTIME_FAILURE
            {
                self.down(format!("{e}: {NO_RUNTIME_HELP}"))
            } else {
                self.down(format!("xrEnumerateInstanceExtensionProperties: {e}"))
            }
        })?;
        if !available.mnd_headless {
            return Err(self.bad(
                "the OpenXR runtime does not offer XR_MND_headless, so no session is possible \
                 without a graphics binding, and the capture daemon renders nothing. Use a \
                 runtime with headless support (Monado, or lingo-xr-runtime for tests), or \
                 record the headset with `--headset sim|replay:TAKE` instead",
            ));
        }
        if !available.khr_convert_timespec_time {
            return Err(self.bad(
                "the OpenXR runtime does not offer XR_KHR_convert_timespec_time, which the \
                 source needs to locate the head at the runtime's current time (xrWaitFrame is \
                 not usable in a headless session)",
            ));
        }
        let mut exts = xr::ExtensionSet::default();
        exts.mnd_headless = true;
        exts.khr_convert_timespec_time = true;
        let instance = create_instance(&entry, &exts).map_err(|e| match e {
            xr::sys::Result::ERROR_RUNTIME_UNAVAILABLE | xr::sys::Result::ERROR_RUNTIME_FAILURE => {
                self.down(format!("xrCreateInstance: {e}: {NO_RUNTIME_HELP}"))
            }
            other => self.down(format!("xrCreateInstance: {other}")),
        })?;
        let timespec = instance.exts().khr_convert_timespec_time.ok_or_else(|| {
            self.bad("the runtime listed XR_KHR_convert_timespec_time but gave no functions")
        })?;
        if let Ok(props) = instance.properties() {
            self.note(format!("openxr runtime '{}' {}", props.runtime_name, props.runtime_version));
        }
        let system = instance
            .system(xr::FormFactor::HEAD_MOUNTED_DISPLAY)
            .map_err(|e| self.down(format!("xrGetSystem(head-mounted display): {e}")))?;
        // SAFETY: a headless session takes no graphics objects; `system` came from `instance`.
        let (session, waiter, stream) = unsafe {
            instance.create_session::<xr::Headless>(system, &xr::headless::SessionCreateInfo {})
        }
        .map_err(|e| self.down(format!("xrCreateSession (headless): {e}")))?;
        let spaces = session
            .enumerate_reference_spaces()
            .map_err(|e| self.down(format!("xrEnumerateReferenceSpaces: {e}")))?;
        for needed in [xr::ReferenceSpaceType::STAGE, xr::ReferenceSpaceType::LOCAL] {
            if !spaces.contains(&needed) {
                return Err(self.bad(format!(
                    "the runtime has no {needed:?} reference space (it offers {spaces:?}); \
                     configure the play area so STAGE exists"
                )));
            }
        }
        let make = |ty| {
            session
                .create_reference_space(ty, xr::Posef::IDENTITY)
                .map_err(|e| self.down(format!("xrCreateReferenceSpace({ty:?}): {e}")))
        };
        let stage = make(xr::ReferenceSpaceType::STAGE)?;
        let local = make(xr::ReferenceSpaceType::LOCAL)?;
        let view = make(xr::ReferenceSpaceType::VIEW)?;
        Ok(Connection {
            view,
            stage,
            _local: local,
            session,
            _frames: (waiter, stream),
            timespec,
            instance,
            running: false,
        })
    }

    /// Handles queued runtime events; an error means the connection is over.
    fn pump_events(&mut self) -> Result<(), SourceError> {
        let mut buf = xr::EventDataBuffer::new();
        loop {
            let Some(conn) = &self.conn else { return Ok(()) };
            let event = match conn.instance.poll_event(&mut buf) {
                Ok(Some(e)) => e,
                Ok(None) => return Ok(()),
                Err(e) => {
                    self.conn = None;
                    return Err(self.down(format!("xrPollEvent: {e}")));
                }
            };
            match event {
                xr::Event::SessionStateChanged(s) => {
                    let state = s.state();
                    self.note(format!("openxr session {state:?}"));
                    let Some(conn) = &mut self.conn else { return Ok(()) };
                    match state {
                        xr::SessionState::READY if !conn.running => {
                            // The view configuration is ignored by headless sessions.
                            let begun =
                                conn.session.begin(xr::ViewConfigurationType::PRIMARY_STEREO);
                            conn.running = begun.is_ok();
                            if let Err(e) = begun {
                                self.conn = None;
                                return Err(self.down(format!("xrBeginSession: {e}")));
                            }
                        }
                        xr::SessionState::STOPPING => {
                            // Ending can only fail when the session is already gone.
                            let _ = conn.session.end();
                            self.conn = None;
                            return Err(self.down("the runtime stopped the session"));
                        }
                        xr::SessionState::EXITING | xr::SessionState::LOSS_PENDING => {
                            self.conn = None;
                            return Err(
                                self.down(format!("the runtime ended the session ({state:?})"))
                            );
                        }
                        _ => {}
                    }
                }
                xr::Event::InstanceLossPending(_) => {
                    self.conn = None;
                    return Err(
                        self.down("the OpenXR runtime is going away (instance loss pending)")
                    );
                }
                _ => {}
            }
        }
    }

    /// `CLOCK_MONOTONIC` → `XrTime` through the extension.
    fn xr_time_of(
        &self,
        conn: &Connection,
        ts: &libc::timespec,
    ) -> Result<xr::Time, xr::sys::Result> {
        let mut t = xr::Time::from_nanos(0);
        // SAFETY: the function pointer belongs to `conn.instance`, which is alive; both
        // pointers are to valid locals.
        let r = unsafe {
            (conn.timespec.convert_timespec_time_to_time)(conn.instance.as_raw(), ts, &mut t)
        };
        if r.into_raw() < 0 { Err(r) } else { Ok(t) }
    }

    /// `XrTime` → `CLOCK_MONOTONIC` ns through the extension.
    fn mono_of(&self, conn: &Connection, t: xr::Time) -> Result<i64, xr::sys::Result> {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: as in `xr_time_of`.
        let r = unsafe {
            (conn.timespec.convert_time_to_timespec_time)(conn.instance.as_raw(), t, &mut ts)
        };
        if r.into_raw() < 0 { Err(r) } else { Ok(timespec_ns(&ts)) }
    }

    /// Waits for the next tick of the configured rate.
    fn pace(&mut self) {
        let period = Duration::from_secs_f64(1.0 / self.cfg.rate_hz.clamp(1.0, 10_000.0));
        let now = Instant::now();
        let tick = match self.next_tick {
            // More than a period behind: start over from now rather than burst.
            Some(t) if t + period >= now => t,
            _ => now,
        };
        if tick > now {
            std::thread::sleep(tick - now);
        }
        self.next_tick = Some(tick + period);
    }
}

impl HeadsetSource for OpenXrHeadset {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: self.cfg.name.clone(),
            kind: SourceKind::Headset,
            frame: "openxr_stage_y_up_m".into(),
            units: "m".into(),
            nominal_rate_hz: Some(self.cfg.rate_hz),
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        self.conn = None;
        self.last_flags = None;
        self.next_tick = None;
        let conn = self.open()?;
        self.conn = Some(conn);
        // The offset between CLOCK_MONOTONIC and the host clock: the tightest of a few reads.
        let mut best: Option<(i64, i64)> = None;
        for _ in 0..5 {
            let h0 = clock.now_ns();
            let m = timespec_ns(&monotonic_timespec());
            let h1 = clock.now_ns();
            if best.is_none_or(|(w, _)| h1 - h0 < w) {
                best = Some((h1 - h0, m - (h0 + h1) / 2));
            }
        }
        self.mono_minus_host_ns = best.map_or(0, |(_, off)| off);
        let deadline = Instant::now() + self.cfg.ready_timeout;
        loop {
            self.pump_events()?;
            if self.conn.as_ref().is_some_and(|c| c.running) {
                break;
            }
            if Instant::now() >= deadline {
                self.conn = None;
                return Err(self.down(format!(
                    "the OpenXR session did not become READY within {:?}",
                    self.cfg.ready_timeout
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        if let Some(conn) = &self.conn {
            let ts = monotonic_timespec();
            if let Ok(t) = self.xr_time_of(conn, &ts)
                && let Ok(l) = conn._local.locate(&conn.stage, t)
            {
                let (p, q) = (l.pose.position, l.pose.orientation);
                let text = format!(
                    "openxr LOCAL origin in STAGE: position [{}, {}, {}] m, orientation xyzw \
                     [{}, {}, {}, {}]",
                    p.x, p.y, p.z, q.x, q.y, q.z, q.w
                );
                self.note(text);
            }
        }
        Ok(())
    }

    fn next_sample(&mut self, clock: &HostClock) -> Result<Option<HeadsetSample>, SourceError> {
        if self.conn.is_none() {
            return Err(self.down("not connected"));
        }
        self.pace();
        self.pump_events()?;
        let Some(conn) = &self.conn else {
            return Err(self.down("the OpenXR connection closed"));
        };
        let ts = monotonic_timespec();
        let host_receive_ns = clock.now_ns();
        let located = self.xr_time_of(conn, &ts).and_then(|t| {
            let loc = conn.view.locate(&conn.stage, t)?;
            let back = self.mono_of(conn, t)?;
            Ok((t, loc, back))
        });
        let (t, loc, back_mono) = match located {
            Ok(v) => v,
            Err(e) if is_lost(e) => {
                self.conn = None;
                return Err(self.down(format!("the OpenXR runtime was lost: {e}")));
            }
            Err(e) => return Err(self.down(format!("xrLocateSpace(VIEW in STAGE): {e}"))),
        };
        let bits = loc.location_flags.into_raw();
        if self.last_flags != Some(bits) {
            let text = match self.last_flags {
                None => format!("tracking flags {}", describe_flags(bits)),
                Some(old) => {
                    let tracked = xr::SpaceLocationFlags::POSITION_TRACKED.into_raw()
                        | xr::SpaceLocationFlags::ORIENTATION_TRACKED.into_raw();
                    let what = if bits & tracked != tracked && old & tracked == tracked {
                        "tracking lost"
                    } else if bits & tracked == tracked && old & tracked != tracked {
                        "tracking regained"
                    } else {
                        "tracking changed"
                    };
                    format!("{what}: flags {} -> {}", describe_flags(old), describe_flags(bits))
                }
            };
            self.note(text);
            self.last_flags = Some(bits);
        }
        let (p, q) = (loc.pose.position, loc.pose.orientation);
        Ok(Some(HeadsetSample {
            xr_time_ns: t.as_nanos(),
            host_receive_ns,
            est_capture_ns: back_mono - self.mono_minus_host_ns,
            position: [p.x, p.y, p.z],
            orientation_xyzw: [q.x, q.y, q.z, q.w],
            flags: LocationFlags::from_bits(bits),
            space: "view".into(),
        }))
    }

    fn take_events(&mut self) -> Vec<EventKind> {
        std::mem::take(&mut self.events)
    }
}
