//! Clock conversions between `CLOCK_MONOTONIC` and the runtime's `XrTime`, through
//! `XR_KHR_convert_timespec_time`: the source stamps every pose on the host clock this way,
//! whether it was located at "now" (headless) or at a frame's predicted display time (Vulkan).
//!
//! This is an FFI module: the conversions are raw extension function pointers.

#![allow(unsafe_code)]

use openxr as xr;

/// `CLOCK_MONOTONIC` now.
pub(super) fn monotonic_timespec() -> libc::timespec {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts
}

/// A timespec as nanoseconds.
pub(super) fn timespec_ns(ts: &libc::timespec) -> i64 {
    ts.tv_sec.saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec)
}

/// `CLOCK_MONOTONIC` now, ns.
pub(super) fn monotonic_ns() -> i64 {
    timespec_ns(&monotonic_timespec())
}

/// The conversion functions of one instance. It holds a clone of the instance, so the
/// function pointers stay valid for as long as this lives (the frame-loop thread has one).
#[derive(Clone)]
pub(super) struct Timespec {
    fp: xr::raw::ConvertTimespecTimeKHR,
    instance: xr::Instance,
}

impl Timespec {
    /// The conversions of `instance`, or `None` when it did not enable the extension.
    pub(super) fn of(instance: &xr::Instance) -> Option<Timespec> {
        let fp = instance.exts().khr_convert_timespec_time?;
        Some(Timespec { fp, instance: instance.clone() })
    }

    /// `CLOCK_MONOTONIC` → `XrTime`.
    pub(super) fn xr_time_of(&self, ts: &libc::timespec) -> Result<xr::Time, xr::sys::Result> {
        let mut t = xr::Time::from_nanos(0);
        // SAFETY: the function pointer belongs to `self.instance`, which this struct keeps
        // alive; both pointers are to valid locals.
        let r =
            unsafe { (self.fp.convert_timespec_time_to_time)(self.instance.as_raw(), ts, &mut t) };
        if r.into_raw() < 0 { Err(r) } else { Ok(t) }
    }

    /// `XrTime` → `CLOCK_MONOTONIC` ns.
    pub(super) fn mono_of(&self, t: xr::Time) -> Result<i64, xr::sys::Result> {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: as in `xr_time_of`.
        let r =
            unsafe { (self.fp.convert_time_to_timespec_time)(self.instance.as_raw(), t, &mut ts) };
        if r.into_raw() < 0 { Err(r) } else { Ok(timespec_ns(&ts)) }
    }
}
