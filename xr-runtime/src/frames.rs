//! The frame loop functions (`xrWaitFrame`, `xrBeginFrame`, `xrEndFrame`): frames on a fixed
//! display grid (`LINGO_XR_DISPLAY_HZ`, 90 by default) from the instance's epoch, each
//! predicted one period after the wait returns. A graphics-bound session goes SYNCHRONIZED,
//! VISIBLE and FOCUSED at its first ended frame, as a compositor-backed runtime does, so an
//! application that runs no frame loop never gets focus.

#![allow(unsafe_code)]

use std::time::Duration;

use openxr_sys as xr;
use xr::Handle as _;

use crate::ffi::{Runtime, guarded, monotonic_ns, session_of, transition};

/// Frame bookkeeping of one session.
#[derive(Debug, Default)]
pub(crate) struct FrameClock {
    /// Grid index of the last frame `xrWaitFrame` handed out.
    last_index: Option<i64>,
    /// Predicted display time of the frame waited and not yet begun.
    waited: Option<i64>,
    /// Predicted display time of the frame begun and not yet ended.
    begun: Option<i64>,
    /// Frames ended so far.
    pub(crate) ended: u64,
}

/// The display period, ns.
pub(crate) fn period_ns() -> i64 {
    let hz = std::env::var("LINGO_XR_DISPLAY_HZ")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|hz| hz.is_finite() && (1.0..=1000.0).contains(hz))
        .unwrap_or(90.0);
    (1e9 / hz).round() as i64
}

/// What a wait hands back once it has slept.
struct Planned {
    wake_mono_ns: i64,
    display_xr_ns: i64,
    period_ns: i64,
    should_render: bool,
}

/// Plans the next frame of a running session (under the runtime's lock, without sleeping).
fn plan(rt: &mut Runtime, h: u64) -> Result<Planned, xr::Result> {
    let inst_id = session_of(rt, h)?.instance;
    let inst = rt.instances.get(&inst_id).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    let epoch = inst.epoch_mono_ns;
    let xr_of = |mono: i64| inst.xr_time_of_mono(mono);
    let period = period_ns();
    let now = monotonic_ns();
    let sess = rt.sessions.get_mut(&h).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if !sess.running {
        return Err(xr::Result::ERROR_SESSION_NOT_RUNNING);
    }
    let next_vsync = (now - epoch).div_euclid(period) + 1;
    let k = sess.frame.last_index.map_or(next_vsync, |last| next_vsync.max(last + 1));
    let wake = epoch + k * period;
    let display = xr_of(wake + period);
    sess.frame.last_index = Some(k);
    sess.frame.waited = Some(display);
    let should_render = matches!(sess.state, xr::SessionState::VISIBLE | xr::SessionState::FOCUSED);
    Ok(Planned { wake_mono_ns: wake, display_xr_ns: display, period_ns: period, should_render })
}

pub(crate) unsafe extern "system" fn wait_frame(
    session: xr::Session,
    _info: *const xr::FrameWaitInfo,
    state: *mut xr::FrameState,
) -> xr::Result {
    if state.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    let mut planned = None;
    let r = guarded(|rt| match plan(rt, session.into_raw()) {
        Ok(p) => {
            planned = Some(p);
            xr::Result::SUCCESS
        }
        Err(e) => e,
    });
    let Some(p) = planned else { return r };
    // Sleep outside the lock, so other threads' calls (events, locate) go on meanwhile.
    let left = p.wake_mono_ns - monotonic_ns();
    if left > 0 {
        std::thread::sleep(Duration::from_nanos(left as u64));
    }
    // SAFETY: checked non-null; the caller owns the struct and its `next` chain.
    let s = unsafe { &mut *state };
    s.predicted_display_time = xr::Time::from_nanos(p.display_xr_ns);
    s.predicted_display_period = xr::Duration::from_nanos(p.period_ns);
    s.should_render = if p.should_render { xr::TRUE } else { xr::FALSE };
    xr::Result::SUCCESS
}

pub(crate) unsafe extern "system" fn begin_frame(
    session: xr::Session,
    _info: *const xr::FrameBeginInfo,
) -> xr::Result {
    guarded(|rt| {
        let sess = match session_of(rt, session.into_raw()) {
            Ok(s) => s,
            Err(e) => return e,
        };
        if !sess.running {
            return xr::Result::ERROR_SESSION_NOT_RUNNING;
        }
        let Some(t) = sess.frame.waited.take() else {
            return xr::Result::ERROR_CALL_ORDER_INVALID;
        };
        // A frame begun while the previous one was never ended discards that one.
        if sess.frame.begun.replace(t).is_some() {
            return xr::Result::FRAME_DISCARDED;
        }
        xr::Result::SUCCESS
    })
}

pub(crate) unsafe extern "system" fn end_frame(
    session: xr::Session,
    info: *const xr::FrameEndInfo,
) -> xr::Result {
    if info.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*info };
    if info.ty != xr::FrameEndInfo::TYPE {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let h = session.into_raw();
        let sess = match session_of(rt, h) {
            Ok(s) => s,
            Err(e) => return e,
        };
        if !sess.running {
            return xr::Result::ERROR_SESSION_NOT_RUNNING;
        }
        let Some(t) = sess.frame.begun.take() else {
            return xr::Result::ERROR_CALL_ORDER_INVALID;
        };
        if info.display_time.as_nanos() != t {
            return xr::Result::ERROR_TIME_INVALID;
        }
        if info.environment_blend_mode != xr::EnvironmentBlendMode::OPAQUE {
            return xr::Result::ERROR_ENVIRONMENT_BLEND_MODE_UNSUPPORTED;
        }
        // There are no swapchains, so any layer is invalid.
        if info.layer_count != 0 {
            return xr::Result::ERROR_LAYER_INVALID;
        }
        sess.frame.ended += 1;
        if sess.graphics && sess.state == xr::SessionState::READY {
            use xr::SessionState as S;
            return transition(rt, h, &[S::SYNCHRONIZED, S::VISIBLE, S::FOCUSED]);
        }
        xr::Result::SUCCESS
    })
}
