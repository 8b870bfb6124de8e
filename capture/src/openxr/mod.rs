//! The OpenXR headset source (feature `openxr`): the VIEW pose and the left and right
//! controllers' grip poses located in STAGE space, through the Khronos loader loaded at run
//! time (`libopenxr_loader.so.1`, Debian `libopenxr-loader1`).
//! It takes one of two paths, and reports which (with the runtime and its extensions) on
//! stderr and as events:
//!
//! - **Headless** (`XR_MND_headless`, Monado and our test runtime): no graphics, no frame
//!   loop. Each tick of the configured rate (90 Hz by default) reads `CLOCK_MONOTONIC`,
//!   converts it to `XrTime` (`xrConvertTimespecTimeToTimeKHR`, not `xrWaitFrame`, which
//!   misbehaves headless) and locates VIEW at that time.
//! - **Vulkan** (`XR_KHR_vulkan_enable2`, every other runtime): a Vulkan instance and device
//!   made through the runtime (`vulkan.rs`), no window; the session is bound to them and a frame
//!   loop on its own thread (`frame_loop.rs`) waits, begins and ends frames with no layers, so
//!   the runtime keeps the session running and focused. VIEW is located at each frame's
//!   predicted display time, so samples come at the runtime's display rate.
//!
//! The controllers (`controllers.rs`: an action set with a grip-pose action per hand, bindings
//! suggested for the simple, Touch, Index and Vive controller profiles, one action space per
//! hand) are synced while the session is FOCUSED and located at the same `XrTime` as VIEW, so
//! each sample carries both grips; one inactive or located with no valid bit is absent.
//!
//! Either way the sample's capture time is its `XrTime` converted to the monotonic clock
//! (`XR_KHR_convert_timespec_time`) and shifted onto the daemon's [`HostClock`]. Tracking-flag
//! changes of the head and of each controller (present, absent, flags), interaction profile
//! changes and every session state become events (`note`s naming the source).
//! `XrEventDataInstanceLossPending`, `XR_ERROR_INSTANCE_LOST` or a session that the runtime
//! stops give a [`SourceError::Disconnected`], so the runner records a source-down event and
//! reconnects with backoff. `LINGO_OPENXR_PATH=headless|vulkan` forces a path (the default
//! prefers headless).
//!
//! This is an FFI module: loading the loader and creating sessions are `unsafe` calls of the
//! `openxr` crate; the raw calls live in `instance.rs`, `timespec.rs` and `vulkan.rs`.

#![allow(unsafe_code)]

mod controllers;
mod frame_loop;
mod instance;
mod timespec;
mod vulkan;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use lingo_schemas::{
    ControllerPose, EventKind, HeadsetSample, LocationFlags, SourceInfo, SourceKind,
};
use openxr as xr;

use crate::clock::HostClock;
use crate::source::{HeadsetSource, SourceError};
use controllers::{Controllers, Grips};
use frame_loop::{Frame, FrameLoop, Spaces};
use timespec::{Timespec, monotonic_timespec, timespec_ns};

/// The loader's file name (the Debian package `libopenxr-loader1` installs it).
pub const LOADER_LIB: &str = "libopenxr_loader.so.1";

const HEADLESS: &str = "XR_MND_headless";
const VULKAN2: &str = "XR_KHR_vulkan_enable2";
const TIMESPEC: &str = "XR_KHR_convert_timespec_time";

/// Which kind of session the source asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XrPath {
    /// Headless when the runtime offers it, otherwise Vulkan.
    Auto,
    /// `XR_MND_headless` only.
    Headless,
    /// A Vulkan-bound session even where headless is offered (to test that path on Monado).
    Vulkan,
}

impl XrPath {
    /// The path `LINGO_OPENXR_PATH` names (`headless`, `vulkan`; anything else is `Auto`).
    pub fn from_env() -> XrPath {
        match std::env::var("LINGO_OPENXR_PATH").as_deref() {
            Ok("headless") => XrPath::Headless,
            Ok("vulkan") => XrPath::Vulkan,
            _ => XrPath::Auto,
        }
    }
}

/// How the OpenXR source runs.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenXrConfig {
    /// Source name in the manifest and events.
    pub name: String,
    /// Sampling rate of the headless path, Hz (90 by default); the Vulkan path samples once
    /// per frame, at the runtime's rate.
    pub rate_hz: f64,
    /// The loader library to open; `None` opens [`LOADER_LIB`] from the library path.
    pub loader_path: Option<std::path::PathBuf>,
    /// How long `connect` waits for the session to become READY, and the Vulkan path for a
    /// frame before it calls the runtime gone.
    pub ready_timeout: Duration,
    /// Which session to ask for (default: [`XrPath::from_env`]).
    pub path: XrPath,
}

impl Default for OpenXrConfig {
    fn default() -> Self {
        OpenXrConfig {
            name: "headset".into(),
            rate_hz: 90.0,
            loader_path: None,
            ready_timeout: Duration::from_secs(5),
            path: XrPath::from_env(),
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

/// How a connection's frames are driven.
enum Frames {
    /// Headless: frames are never waited; the objects are only kept with the session.
    Headless(#[allow(dead_code)] (xr::FrameWaiter, xr::FrameStream<xr::Headless>)),
    /// Vulkan before `xrBeginSession`: the objects the loop will take.
    Ready(Box<(xr::FrameWaiter, xr::FrameStream<xr::Vulkan>)>),
    /// Vulkan, session running: the loop's thread.
    Running(FrameLoop),
    /// Vulkan after the loop stopped.
    Stopped,
}

/// The live objects of one connection, dropped frame loop first, instance last (the session
/// drops the Vulkan device after itself, as its drop guard).
struct Connection {
    frames: Frames,
    spaces: Arc<Spaces>,
    session: xr::Session<xr::AnyGraphics>,
    times: Timespec,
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
    /// Each controller's last state (`Some(None)`: absent), `None` before its first sample.
    last_grips: [Option<Option<u64>>; 2],
    /// The last failure of the controllers' sync or locate that was noted.
    grip_failure: Option<xr::sys::Result>,
    next_tick: Option<Instant>,
    /// `CLOCK_MONOTONIC` ns minus host-clock ns, measured at connect.
    mono_minus_host_ns: i64,
    /// The last report printed, so a reconnect to the same runtime does not repeat it.
    printed: Option<Vec<String>>,
    /// Frames the Vulkan loop dropped that have been reported.
    dropped_reported: u64,
    /// The runtime's display rate, once the Vulkan frame loop reported its period: samples
    /// come at that rate, which `info` then reports instead of the configured one.
    display_hz: Option<f64>,
}

impl std::fmt::Debug for OpenXrHeadset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenXrHeadset")
            .field("cfg", &self.cfg)
            .field("connected", &self.conn.is_some())
            .finish()
    }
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

/// The lines the source prints when it connects: the runtime, its extensions, the path.
pub fn report_lines(
    runtime: &str,
    version: &str,
    extensions: &[(String, u32)],
    path: &str,
) -> Vec<String> {
    let exts: Vec<String> = extensions.iter().map(|(n, v)| format!("{n} v{v}")).collect();
    vec![
        format!("openxr runtime: {runtime} {version}"),
        format!("openxr extensions: {}", exts.join(", ")),
        format!("openxr path: {path}"),
    ]
}

/// What `open` settled on before it creates the session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Chosen {
    Headless,
    Vulkan,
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
            last_grips: [None, None],
            grip_failure: None,
            next_tick: None,
            mono_minus_host_ns: 0,
            printed: None,
            dropped_reported: 0,
            display_hz: None,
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

    /// The runtime's extensions, with the no-runtime error made helpful.
    fn runtime_extensions(&self, entry: &xr::Entry) -> Result<Vec<(String, u32)>, SourceError> {
        instance::extension_properties(entry).map_err(|e| {
            if e == xr::sys::Result::ERROR_RUNTIME_UNAVAILABLE
                || e == xr::sys::Result::ERROR_RUNTIME_FAILURE
            {
                self.down(format!("{e}: {NO_RUNTIME_HELP}"))
            } else {
                self.down(format!("xrEnumerateInstanceExtensionProperties: {e}"))
            }
        })
    }

    /// The path to take given what the runtime offers and what the config asks for.
    fn choose(&self, offered: &[(String, u32)]) -> Result<Chosen, SourceError> {
        let has = |name: &str| offered.iter().any(|(n, _)| n == name);
        if !has(TIMESPEC) {
            return Err(self.bad(format!(
                "the OpenXR runtime does not offer {TIMESPEC}, which the source needs to put \
                 the runtime's times on the host clock"
            )));
        }
        let (headless, vulkan) = (has(HEADLESS), has(VULKAN2));
        match self.cfg.path {
            XrPath::Auto | XrPath::Headless if headless => Ok(Chosen::Headless),
            XrPath::Auto | XrPath::Vulkan if vulkan => Ok(Chosen::Vulkan),
            XrPath::Headless => Err(self.bad(format!(
                "LINGO_OPENXR_PATH=headless, but the OpenXR runtime does not offer {HEADLESS}"
            ))),
            XrPath::Vulkan => Err(self.bad(format!(
                "LINGO_OPENXR_PATH=vulkan, but the OpenXR runtime does not offer {VULKAN2}"
            ))),
            XrPath::Auto => Err(self.bad(format!(
                "the OpenXR runtime offers neither {HEADLESS} nor {VULKAN2}, so the source can \
                 make no session (a headless one, or one bound to a Vulkan device it creates \
                 without a window). Use a runtime with either, or record the headset with \
                 `--headset sim|replay:TAKE` instead"
            ))),
        }
    }

    fn create(&self, entry: &xr::Entry, chosen: Chosen) -> Result<xr::Instance, SourceError> {
        let mut exts = xr::ExtensionSet::default();
        exts.khr_convert_timespec_time = true;
        let names = match chosen {
            Chosen::Headless => {
                exts.mnd_headless = true;
                [c"XR_MND_headless", c"XR_KHR_convert_timespec_time"]
            }
            Chosen::Vulkan => {
                exts.khr_vulkan_enable2 = true;
                [c"XR_KHR_vulkan_enable2", c"XR_KHR_convert_timespec_time"]
            }
        };
        instance::create_instance(entry, &names, &exts).map_err(|e| match e {
            xr::sys::Result::ERROR_RUNTIME_UNAVAILABLE => {
                self.down(format!("xrCreateInstance: {e}: {NO_RUNTIME_HELP}"))
            }
            // The runtime was found (it listed its extensions) but could not start.
            xr::sys::Result::ERROR_RUNTIME_FAILURE => self.down(format!(
                "xrCreateInstance: {e}: the runtime was found but failed; if it runs as a \
                 service (monado-service, SteamVR, WiVRn), check that the service is running"
            )),
            other => self.down(format!("xrCreateInstance: {other}")),
        })
    }

    /// A headless session.
    fn headless_session(
        &self,
        instance: &xr::Instance,
        system: xr::SystemId,
    ) -> Result<(xr::Session<xr::AnyGraphics>, Frames), SourceError> {
        // SAFETY: a headless session takes no graphics objects; `system` came from `instance`.
        let made = unsafe {
            instance.create_session::<xr::Headless>(system, &xr::headless::SessionCreateInfo {})
        };
        let (session, waiter, stream) =
            made.map_err(|e| self.down(format!("xrCreateSession (headless): {e}")))?;
        Ok((session.into_any_graphics(), Frames::Headless((waiter, stream))))
    }

    /// A session bound to a Vulkan device made through the runtime; also the device's name.
    fn vulkan_session(
        &self,
        instance: &xr::Instance,
        system: xr::SystemId,
    ) -> Result<(xr::Session<xr::AnyGraphics>, Frames, String), SourceError> {
        let device = vulkan::VulkanDevice::create(instance, system).map_err(|e| self.bad(e))?;
        let binding = device.binding();
        let description = device.description.clone();
        // SAFETY: the binding names the instance, physical device and device the runtime made
        // for `system`; the device is the session's drop guard, so it outlives the session.
        let made = unsafe {
            instance.create_session_with_guard::<xr::Vulkan>(system, &binding, Box::new(device))
        };
        let (session, waiter, stream) =
            made.map_err(|e| self.down(format!("xrCreateSession (Vulkan binding): {e}")))?;
        let frames = Frames::Ready(Box::new((waiter, stream)));
        Ok((session.into_any_graphics(), frames, description))
    }

    /// The STAGE, LOCAL and VIEW reference spaces.
    fn spaces(&self, session: &xr::Session<xr::AnyGraphics>) -> Result<Spaces, SourceError> {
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
        Ok(Spaces {
            stage: make(xr::ReferenceSpaceType::STAGE)?,
            local: make(xr::ReferenceSpaceType::LOCAL)?,
            view: make(xr::ReferenceSpaceType::VIEW)?,
            controllers: None,
            focused: AtomicBool::new(false),
        })
    }

    /// The controllers' input objects, or `None` after a note saying why the runtime gave
    /// none (the head is recorded regardless).
    fn controllers(
        &mut self,
        instance: &xr::Instance,
        session: &xr::Session<xr::AnyGraphics>,
    ) -> Option<Controllers> {
        match Controllers::create(instance, session) {
            Ok((c, refused)) => {
                for line in refused {
                    self.note(format!("openxr controllers: {line}"));
                }
                Some(c)
            }
            Err(e) => {
                self.note(format!("openxr controllers unavailable, head only: {e}"));
                None
            }
        }
    }

    fn open(&mut self) -> Result<Connection, SourceError> {
        let entry = self.entry()?;
        let offered = self.runtime_extensions(&entry)?;
        let chosen = self.choose(&offered)?;
        let instance = self.create(&entry, chosen)?;
        let times = Timespec::of(&instance).ok_or_else(|| {
            self.bad(format!("the runtime listed {TIMESPEC} but gave no functions"))
        })?;
        let (name, version) = match instance.properties() {
            Ok(p) => (p.runtime_name, p.runtime_version.to_string()),
            Err(e) => (format!("(xrGetInstanceProperties: {e})"), "?".into()),
        };
        let system = instance
            .system(xr::FormFactor::HEAD_MOUNTED_DISPLAY)
            .map_err(|e| self.down(format!("xrGetSystem(head-mounted display): {e}")))?;
        let (session, frames, path) = match chosen {
            Chosen::Headless => {
                let (s, f) = self.headless_session(&instance, system)?;
                (s, f, format!("headless ({HEADLESS}; no graphics, no frame loop)"))
            }
            Chosen::Vulkan => {
                let (s, f, device) = self.vulkan_session(&instance, system)?;
                let why = if offered.iter().any(|(n, _)| n == HEADLESS) {
                    "asked for by LINGO_OPENXR_PATH=vulkan"
                } else {
                    "the runtime has no XR_MND_headless"
                };
                (s, f, format!("vulkan ({VULKAN2} on {device}, no window; {why})"))
            }
        };
        let mut spaces = self.spaces(&session)?;
        spaces.controllers = self.controllers(&instance, &session);
        self.report(report_lines(&name, &version, &offered, &path));
        Ok(Connection {
            frames,
            spaces: Arc::new(spaces),
            session,
            times,
            instance,
            running: false,
        })
    }

    /// Prints the connection report on stderr (once per distinct report) and records it.
    fn report(&mut self, lines: Vec<String>) {
        if self.printed.as_ref() != Some(&lines) {
            for line in &lines {
                eprintln!("{}: {line}", self.cfg.name);
            }
        }
        for line in &lines {
            self.note(line.clone());
        }
        self.printed = Some(lines);
    }

    /// Ends the connection with a source-down error.
    fn drop_conn(&mut self, reason: impl Into<String>) -> SourceError {
        self.conn = None;
        self.down(reason)
    }

    /// Begins a READY session and, on the Vulkan path, starts its frame loop.
    fn begin(&mut self) -> Result<(), SourceError> {
        let name = self.cfg.name.clone();
        let Some(conn) = &mut self.conn else { return Ok(()) };
        // The view configuration is ignored by headless sessions.
        if let Err(e) = conn.session.begin(xr::ViewConfigurationType::PRIMARY_STEREO) {
            return Err(self.drop_conn(format!("xrBeginSession: {e}")));
        }
        conn.running = true;
        if let Frames::Ready(_) = conn.frames {
            let Frames::Ready(frames) = std::mem::replace(&mut conn.frames, Frames::Stopped) else {
                unreachable!("matched just above")
            };
            match FrameLoop::spawn(&name, *frames, conn.spaces.clone(), conn.times.clone()) {
                Ok(l) => conn.frames = Frames::Running(l),
                Err(e) => return Err(self.drop_conn(format!("cannot start the frame loop: {e}"))),
            }
        }
        Ok(())
    }

    /// Handles one session state change; an error means the connection is over.
    fn on_state(&mut self, state: xr::SessionState) -> Result<(), SourceError> {
        self.note(format!("openxr session {state:?}"));
        let Some(conn) = &mut self.conn else { return Ok(()) };
        conn.spaces.focused.store(state == xr::SessionState::FOCUSED, Ordering::Relaxed);
        match state {
            xr::SessionState::READY if !conn.running => self.begin(),
            xr::SessionState::STOPPING => {
                // The loop must be out of its frame calls before the session ends.
                conn.frames = Frames::Stopped;
                // Ending can only fail when the session is already gone.
                let _ = conn.session.end();
                Err(self.drop_conn("the runtime stopped the session"))
            }
            xr::SessionState::EXITING | xr::SessionState::LOSS_PENDING => {
                Err(self.drop_conn(format!("the runtime ended the session ({state:?})")))
            }
            _ => Ok(()),
        }
    }

    /// Handles queued runtime events; an error means the connection is over.
    fn pump_events(&mut self) -> Result<(), SourceError> {
        let mut buf = xr::EventDataBuffer::new();
        loop {
            let Some(conn) = &self.conn else { return Ok(()) };
            let event = match conn.instance.poll_event(&mut buf) {
                Ok(Some(e)) => e,
                Ok(None) => return Ok(()),
                Err(e) => return Err(self.drop_conn(format!("xrPollEvent: {e}"))),
            };
            match event {
                xr::Event::SessionStateChanged(s) => self.on_state(s.state())?,
                xr::Event::InteractionProfileChanged(_) => {
                    let text = conn.spaces.controllers.as_ref().map(|c| c.profiles(&conn.instance));
                    if let Some(text) = text {
                        self.note(format!("openxr interaction profiles: {text}"));
                    }
                }
                xr::Event::InstanceLossPending(_) => {
                    self.note("openxr instance loss pending".into());
                    return Err(
                        self.drop_conn("the OpenXR runtime is going away (instance loss pending)")
                    );
                }
                _ => {}
            }
        }
    }

    /// Waits for the next tick of the configured rate (headless path).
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

    /// Records a change of the location flags as an event.
    fn note_flags(&mut self, bits: u64) {
        if self.last_flags == Some(bits) {
            return;
        }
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

    /// Records a change of a controller's state (present with its flags, or absent).
    fn note_grip(&mut self, hand: usize, pose: Option<&ControllerPose>) {
        let now = pose.map(|p| p.flags.bits());
        let before = self.last_grips[hand];
        if before == Some(now) {
            return;
        }
        self.last_grips[hand] = Some(now);
        let side = ["left", "right"][hand];
        let state = |s: Option<u64>| match s {
            Some(bits) => format!("flags {}", describe_flags(bits)),
            None => "absent (inactive or untracked)".into(),
        };
        let text = match (before, now) {
            (None, _) => format!("{side} controller: {}", state(now)),
            (Some(Some(_)), None) => format!("{side} controller: tracking lost: {}", state(now)),
            (Some(None), Some(_)) => {
                format!("{side} controller: tracking regained: {}", state(now))
            }
            (Some(old), _) => {
                format!("{side} controller: tracking changed: {} -> {}", state(old), state(now))
            }
        };
        self.note(text);
    }

    /// The grips, or both absent after a note when the controllers' calls failed; an error
    /// when the failure says the runtime is gone.
    fn grips_or_absent(&mut self, r: Result<Grips, xr::sys::Result>) -> Result<Grips, SourceError> {
        match r {
            Ok(g) => Ok(g),
            Err(e) if is_lost(e) => {
                Err(self.drop_conn(format!("the OpenXR runtime was lost: {e}")))
            }
            Err(e) => {
                if self.grip_failure != Some(e) {
                    self.note(format!(
                        "openxr controllers: xrSyncActions/xrLocateSpace failed ({e}); recorded \
                         as absent"
                    ));
                    self.grip_failure = Some(e);
                }
                Ok([None, None])
            }
        }
    }

    /// The sample of a located VIEW and grips (capture and receive times on the host clock).
    fn sample(
        &mut self,
        t: xr::Time,
        loc: &xr::SpaceLocation,
        grips: Grips,
        capture_mono_ns: i64,
        host_receive_ns: i64,
    ) -> HeadsetSample {
        let bits = loc.location_flags.into_raw();
        self.note_flags(bits);
        for (hand, grip) in grips.iter().enumerate() {
            self.note_grip(hand, grip.as_ref());
        }
        let (p, q) = (loc.pose.position, loc.pose.orientation);
        HeadsetSample {
            xr_time_ns: t.as_nanos(),
            host_receive_ns,
            est_capture_ns: capture_mono_ns - self.mono_minus_host_ns,
            position: [p.x, p.y, p.z],
            orientation_xyzw: [q.x, q.y, q.z, q.w],
            flags: LocationFlags::from_bits(bits),
            space: "view".into(),
            left_grip: grips[0],
            right_grip: grips[1],
        }
    }

    /// Headless: VIEW and the grips located at the runtime's "now", at the configured rate.
    fn headless_sample(&mut self, clock: &HostClock) -> Result<HeadsetSample, SourceError> {
        self.pace();
        self.pump_events()?;
        let Some(conn) = &self.conn else {
            return Err(self.down("the OpenXR connection closed"));
        };
        let ts = monotonic_timespec();
        let host_receive_ns = clock.now_ns();
        let located = conn.times.xr_time_of(&ts).and_then(|t| {
            let loc = conn.spaces.view.locate(&conn.spaces.stage, t)?;
            let grips = conn.spaces.grips(t);
            let back = conn.times.mono_of(t)?;
            Ok((t, loc, grips, back))
        });
        match located {
            Ok((t, loc, grips, back)) => {
                let grips = self.grips_or_absent(grips)?;
                Ok(self.sample(t, &loc, grips, back, host_receive_ns))
            }
            Err(e) if is_lost(e) => {
                Err(self.drop_conn(format!("the OpenXR runtime was lost: {e}")))
            }
            Err(e) => Err(self.down(format!("xrLocateSpace(VIEW in STAGE): {e}"))),
        }
    }

    /// Vulkan: the next frame's VIEW and grips, located by the frame loop at its predicted
    /// display time.
    fn frame_sample(&mut self) -> Result<HeadsetSample, SourceError> {
        let deadline = Instant::now() + self.cfg.ready_timeout;
        loop {
            self.pump_events()?;
            let Some(Connection { frames: Frames::Running(frames), .. }) = &self.conn else {
                return Err(self.drop_conn("the OpenXR frame loop is not running"));
            };
            let dropped = frames.dropped();
            match frames.recv(Duration::from_millis(50)) {
                Ok(Frame::Located(f)) => {
                    if self.last_flags.is_none() {
                        let hz = 1e9 / f.period_ns.max(1) as f64;
                        self.note(format!(
                            "openxr display period {:.3} ms ({hz:.1} Hz): one sample per frame",
                            f.period_ns as f64 / 1e6,
                        ));
                        self.display_hz = Some(hz).filter(|h| h.is_finite() && *h > 0.0);
                    }
                    if dropped > self.dropped_reported {
                        self.note(format!(
                            "openxr: {dropped} frames dropped so far (the recorder fell behind)"
                        ));
                        self.dropped_reported = dropped;
                    }
                    let receive = f.located_mono_ns - self.mono_minus_host_ns;
                    let grips = self.grips_or_absent(f.grips)?;
                    return Ok(self.sample(
                        f.xr_time,
                        &f.location,
                        grips,
                        f.display_mono_ns,
                        receive,
                    ));
                }
                Ok(Frame::Failed { call, result }) if is_lost(result) => {
                    return Err(
                        self.drop_conn(format!("the OpenXR runtime was lost: {call}: {result}"))
                    );
                }
                Ok(Frame::Failed { call, result }) => {
                    return Err(self.drop_conn(format!("the frame loop stopped: {call}: {result}")));
                }
                Err(_) if Instant::now() < deadline => {}
                Err(_) => {
                    return Err(self.drop_conn(format!(
                        "no OpenXR frame within {:?}",
                        self.cfg.ready_timeout
                    )));
                }
            }
        }
    }

    /// Measures `CLOCK_MONOTONIC` minus the host clock: the tightest of a few paired reads.
    fn measure_offset(&mut self, clock: &HostClock) {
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
    }

    /// Notes where LOCAL's origin lies in STAGE (once per connection).
    fn note_local_origin(&mut self) {
        let Some(conn) = &self.conn else { return };
        let ts = monotonic_timespec();
        let Ok(t) = conn.times.xr_time_of(&ts) else { return };
        let Ok(l) = conn.spaces.local.locate(&conn.spaces.stage, t) else { return };
        let (p, q) = (l.pose.position, l.pose.orientation);
        self.note(format!(
            "openxr LOCAL origin in STAGE: position [{}, {}, {}] m, orientation xyzw \
             [{}, {}, {}, {}]",
            p.x, p.y, p.z, q.x, q.y, q.z, q.w
        ));
    }
}

impl HeadsetSource for OpenXrHeadset {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: self.cfg.name.clone(),
            kind: SourceKind::Headset,
            frame: "openxr_stage_y_up_m".into(),
            units: "m".into(),
            nominal_rate_hz: Some(self.display_hz.unwrap_or(self.cfg.rate_hz)),
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        self.conn = None;
        self.last_flags = None;
        self.last_grips = [None, None];
        self.grip_failure = None;
        self.next_tick = None;
        self.dropped_reported = 0;
        let conn = self.open()?;
        self.conn = Some(conn);
        self.measure_offset(clock);
        let deadline = Instant::now() + self.cfg.ready_timeout;
        loop {
            self.pump_events()?;
            if self.conn.as_ref().is_some_and(|c| c.running) {
                break;
            }
            if Instant::now() >= deadline {
                return Err(self.drop_conn(format!(
                    "the OpenXR session did not become READY within {:?}",
                    self.cfg.ready_timeout
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.note_local_origin();
        Ok(())
    }

    fn next_sample(&mut self, clock: &HostClock) -> Result<Option<HeadsetSample>, SourceError> {
        match &self.conn {
            None => Err(self.down("not connected")),
            Some(Connection { frames: Frames::Headless(_), .. }) => {
                self.headless_sample(clock).map(Some)
            }
            Some(_) => self.frame_sample().map(Some),
        }
    }

    fn take_events(&mut self) -> Vec<EventKind> {
        std::mem::take(&mut self.events)
    }
}
