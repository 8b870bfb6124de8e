//! A safe wrapper over the SDK's C client: one owned `CClient`, result codes turned into
//! [`ViconError`], names passed as C strings and read back from bounded buffers.
#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::ptr::NonNull;

use crate::vicon::ffi;

/// The SDK's `CResult`, with `Success` (2) split off into `Ok`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResultCode {
    /// `UnknownResult`.
    Unknown,
    /// `NotImplemented`.
    NotImplemented,
    /// `InvalidHostName`: the host could not be resolved or parsed.
    InvalidHostName,
    /// `ClientAlreadyConnected`.
    ClientAlreadyConnected,
    /// `ClientConnectionFailed`: nothing accepted the TCP connection.
    ClientConnectionFailed,
    /// `NotConnected`: the connection is gone.
    NotConnected,
    /// `NoFrame`: no frame arrived within the SDK's wait (1 s), or none fetched yet.
    NoFrame,
    /// `InvalidIndex`.
    InvalidIndex,
    /// `InvalidSubjectName`.
    InvalidSubjectName,
    /// `InvalidSegmentName`.
    InvalidSegmentName,
    /// `InvalidMarkerName`.
    InvalidMarkerName,
    /// `CoLinearAxes` (axis mapping).
    CoLinearAxes,
    /// `LeftHandedAxes` (axis mapping).
    LeftHandedAxes,
    /// `InvalidOperation`.
    InvalidOperation,
    /// `NotSupported`.
    NotSupported,
    /// `NotPresent`.
    NotPresent,
    /// Any other code, as the SDK gave it.
    Other(i32),
}

impl ResultCode {
    /// Maps a raw code; `None` for `Success`.
    pub fn from_raw(code: i32) -> Option<ResultCode> {
        use ffi::CResult as R;
        let c = u32::try_from(code).ok();
        Some(match c {
            Some(R::Success) => return None,
            Some(R::UnknownResult) => ResultCode::Unknown,
            Some(R::NotImplemented) => ResultCode::NotImplemented,
            Some(R::InvalidHostName) => ResultCode::InvalidHostName,
            Some(R::ClientAlreadyConnected) => ResultCode::ClientAlreadyConnected,
            Some(R::ClientConnectionFailed) => ResultCode::ClientConnectionFailed,
            Some(R::NotConnected) => ResultCode::NotConnected,
            Some(R::NoFrame) => ResultCode::NoFrame,
            Some(R::InvalidIndex) => ResultCode::InvalidIndex,
            Some(R::InvalidSubjectName) => ResultCode::InvalidSubjectName,
            Some(R::InvalidSegmentName) => ResultCode::InvalidSegmentName,
            Some(R::InvalidMarkerName) => ResultCode::InvalidMarkerName,
            Some(R::CoLinearAxes) => ResultCode::CoLinearAxes,
            Some(R::LeftHandedAxes) => ResultCode::LeftHandedAxes,
            Some(R::InvalidOperation) => ResultCode::InvalidOperation,
            Some(R::NotSupported) => ResultCode::NotSupported,
            Some(R::NotPresent) => ResultCode::NotPresent,
            _ => ResultCode::Other(code),
        })
    }
}

impl std::fmt::Display for ResultCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ResultCode::Other(c) => write!(f, "result code {c}"),
            other => write!(f, "{other:?}"),
        }
    }
}

/// A failed SDK call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ViconError {
    /// The SDK returned a result other than `Success`.
    #[error("Vicon DataStream SDK {call}: {code}")]
    Sdk {
        /// The C function.
        call: &'static str,
        /// What it returned.
        code: ResultCode,
    },
    /// A name or host cannot be passed to C.
    #[error("Vicon DataStream SDK {call}: {text:?} contains a NUL byte")]
    Nul {
        /// The C function.
        call: &'static str,
        /// The text.
        text: String,
    },
    /// `Client_Create` returned null.
    #[error("Vicon DataStream SDK: Client_Create returned no client")]
    NoClient,
}

fn check(call: &'static str, code: c_int) -> Result<(), ViconError> {
    match ResultCode::from_raw(code) {
        None => Ok(()),
        Some(code) => Err(ViconError::Sdk { call, code }),
    }
}

fn cstr(call: &'static str, text: &str) -> Result<CString, ViconError> {
    CString::new(text).map_err(|_| ViconError::Nul { call, text: text.into() })
}

/// How frames travel: the server pushes each one, or the client asks for each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StreamMode {
    /// `ServerPush` (the default): lowest latency.
    #[default]
    ServerPush,
    /// `ClientPull`: one request per `GetFrame`.
    ClientPull,
    /// `ClientPullPreFetch`: the SDK requests the next frame ahead.
    ClientPullPreFetch,
}

/// An axis direction for [`Client::set_axis_mapping`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Up.
    Up,
    /// Down.
    Down,
    /// Left.
    Left,
    /// Right.
    Right,
    /// Forward.
    Forward,
    /// Backward.
    Backward,
}

impl Direction {
    fn raw(self) -> c_int {
        use ffi::CDirection as D;
        (match self {
            Direction::Up => D::Up,
            Direction::Down => D::Down,
            Direction::Left => D::Left,
            Direction::Right => D::Right,
            Direction::Forward => D::Forward,
            Direction::Backward => D::Backward,
        }) as c_int
    }
}

/// The SDK's timecode output, when the server has a timecode source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timecode {
    /// Hours, minutes, seconds, frames, subframe.
    pub hmsf: [u32; 5],
    /// Field flag.
    pub field_flag: bool,
    /// `CTimecodeStandard` (0 = none).
    pub standard: u32,
    /// Subframes per frame.
    pub sub_frames_per_frame: u32,
    /// User bits.
    pub user_bits: u32,
}

const NAME_BUF: usize = 1024;

/// One DataStream SDK client (`Client_Create` … `Client_Destroy`).
#[derive(Debug)]
pub struct Client {
    raw: NonNull<c_void>,
}

// SAFETY: the SDK client is a heap object guarded by its own mutexes; this wrapper hands it
// to one thread at a time (every method takes `&mut self` or `&self` on the owning thread).
unsafe impl Send for Client {}

impl Client {
    /// Creates a client.
    pub fn new() -> Result<Client, ViconError> {
        // SAFETY: no arguments; returns an owned pointer or null.
        let raw = unsafe { ffi::Client_Create() };
        NonNull::new(raw).map(|raw| Client { raw }).ok_or(ViconError::NoClient)
    }

    fn p(&self) -> *mut c_void {
        self.raw.as_ptr()
    }

    /// The SDK version (major, minor, point, revision).
    pub fn version(&self) -> [u32; 4] {
        let mut out = ffi::COutput_GetVersion::default();
        // SAFETY: valid client, valid out pointer to a struct of the bound layout.
        unsafe { ffi::Client_GetVersion(self.p(), &mut out) };
        [out.Major, out.Minor, out.Point, out.Revision]
    }

    /// Connects to `host[:port]` (port 801 when left out).
    pub fn connect(&mut self, host: &str) -> Result<(), ViconError> {
        let h = cstr("Client_Connect", host)?;
        // SAFETY: valid client; `h` outlives the call. Client_Connect returns the result code.
        check("Client_Connect", unsafe { ffi::Client_Connect(self.p(), h.as_ptr()) })
    }

    /// Disconnects (harmless when not connected).
    pub fn disconnect(&mut self) {
        // SAFETY: valid client.
        let _ = unsafe { ffi::Client_Disconnect(self.p()) };
    }

    /// Whether the SDK still has its connection.
    pub fn is_connected(&self) -> bool {
        // SAFETY: valid client.
        unsafe { ffi::Client_IsConnected(self.p()) != 0 }
    }

    /// Asks for segment data.
    pub fn enable_segment_data(&mut self) -> Result<(), ViconError> {
        // SAFETY: valid client.
        check("Client_EnableSegmentData", unsafe { ffi::Client_EnableSegmentData(self.p()) })
    }

    /// Asks for labeled marker data.
    pub fn enable_marker_data(&mut self) -> Result<(), ViconError> {
        // SAFETY: valid client.
        check("Client_EnableMarkerData", unsafe { ffi::Client_EnableMarkerData(self.p()) })
    }

    /// Asks for unlabeled marker data.
    pub fn enable_unlabeled_marker_data(&mut self) -> Result<(), ViconError> {
        // SAFETY: valid client.
        check("Client_EnableUnlabeledMarkerData", unsafe {
            ffi::Client_EnableUnlabeledMarkerData(self.p())
        })
    }

    /// Sets the stream mode.
    pub fn set_stream_mode(&mut self, mode: StreamMode) -> Result<(), ViconError> {
        use ffi::CStreamMode as M;
        let raw = match mode {
            StreamMode::ServerPush => M::ServerPush,
            StreamMode::ClientPull => M::ClientPull,
            StreamMode::ClientPullPreFetch => M::ClientPullPreFetch,
        } as c_int;
        // SAFETY: valid client; `raw` is one of the SDK's stream modes.
        check("Client_SetStreamMode", unsafe { ffi::Client_SetStreamMode(self.p(), raw) })
    }

    /// Sets the axes the SDK reports in (VICON's own: Forward, Left, Up).
    pub fn set_axis_mapping(
        &mut self,
        x: Direction,
        y: Direction,
        z: Direction,
    ) -> Result<(), ViconError> {
        // SAFETY: valid client; directions are SDK enum values.
        check("Client_SetAxisMapping", unsafe {
            ffi::Client_SetAxisMapping(self.p(), x.raw(), y.raw(), z.raw())
        })
    }

    /// How many frames the SDK buffers between `GetFrame` calls (it drops the oldest beyond).
    pub fn set_buffer_size(&mut self, frames: u32) {
        // SAFETY: valid client.
        unsafe { ffi::Client_SetBufferSize(self.p(), frames.max(1)) }
    }

    /// Waits for the next frame (at most about 1 s in ServerPush).
    pub fn get_frame(&mut self) -> Result<(), ViconError> {
        // SAFETY: valid client.
        check("Client_GetFrame", unsafe { ffi::Client_GetFrame(self.p()) })
    }

    /// The frame number of the current frame.
    pub fn frame_number(&self) -> Result<u32, ViconError> {
        let mut o = ffi::COutput_GetFrameNumber::default();
        // SAFETY: valid client and out pointer.
        unsafe { ffi::Client_GetFrameNumber(self.p(), &mut o) };
        check("Client_GetFrameNumber", o.Result).map(|()| o.FrameNumber)
    }

    /// The frame rate, Hz.
    pub fn frame_rate(&self) -> Result<f64, ViconError> {
        let mut o = ffi::COutput_GetFrameRate::default();
        // SAFETY: valid client and out pointer.
        unsafe { ffi::Client_GetFrameRate(self.p(), &mut o) };
        check("Client_GetFrameRate", o.Result).map(|()| o.FrameRateHz)
    }

    /// The hardware frame number.
    pub fn hardware_frame_number(&self) -> Result<u32, ViconError> {
        let mut o = ffi::COutput_GetHardwareFrameNumber::default();
        // SAFETY: valid client and out pointer.
        unsafe { ffi::Client_GetHardwareFrameNumber(self.p(), &mut o) };
        check("Client_GetHardwareFrameNumber", o.Result).map(|()| o.HardwareFrameNumber)
    }

    /// The total latency of the current frame, s.
    pub fn latency_total(&self) -> Result<f64, ViconError> {
        let mut o = ffi::COutput_GetLatencyTotal::default();
        // SAFETY: valid client and out pointer.
        unsafe { ffi::Client_GetLatencyTotal(self.p(), &mut o) };
        check("Client_GetLatencyTotal", o.Result).map(|()| o.Total)
    }

    /// One named latency sample of the current frame, s (`latency_total` is the sum of all of
    /// them, the SDK's own "Network Transmission" estimate included).
    pub fn latency_sample(&self, name: &CStr) -> Result<f64, ViconError> {
        let mut o = ffi::COutput_GetLatencySampleValue::default();
        // SAFETY: valid client, NUL-terminated name, out pointer.
        unsafe { ffi::Client_GetLatencySampleValue(self.p(), name.as_ptr(), &mut o) };
        check("Client_GetLatencySampleValue", o.Result).map(|()| o.Value)
    }

    /// The timecode of the current frame.
    pub fn timecode(&self) -> Result<Timecode, ViconError> {
        let mut o = ffi::COutput_GetTimecode::default();
        // SAFETY: valid client and out pointer.
        unsafe { ffi::Client_GetTimecode(self.p(), &mut o) };
        check("Client_GetTimecode", o.Result)?;
        Ok(Timecode {
            hmsf: [o.Hours, o.Minutes, o.Seconds, o.Frames, o.SubFrame],
            field_flag: o.FieldFlag != 0,
            standard: u32::try_from(o.Standard).unwrap_or(0),
            sub_frames_per_frame: o.SubFramesPerFrame,
            user_bits: o.UserBits,
        })
    }

    fn name(
        call: &'static str,
        f: impl FnOnce(c_int, *mut c_char) -> c_int,
    ) -> Result<String, ViconError> {
        let mut buf = [0 as c_char; NAME_BUF];
        let code = f(NAME_BUF as c_int, buf.as_mut_ptr());
        check(call, code)?;
        buf[NAME_BUF - 1] = 0;
        // SAFETY: the buffer is NUL-terminated (snprintf writes one; the last byte is forced).
        Ok(unsafe { CStr::from_ptr(buf.as_ptr()) }.to_string_lossy().into_owned())
    }

    /// Number of subjects.
    pub fn subject_count(&self) -> Result<u32, ViconError> {
        let mut o = ffi::COutput_GetSubjectCount::default();
        // SAFETY: valid client and out pointer.
        unsafe { ffi::Client_GetSubjectCount(self.p(), &mut o) };
        check("Client_GetSubjectCount", o.Result).map(|()| o.SubjectCount)
    }

    /// Name of subject `index`.
    pub fn subject_name(&self, index: u32) -> Result<String, ViconError> {
        // SAFETY: valid client; the buffer and its size come from `name`.
        Self::name("Client_GetSubjectName", |n, b| unsafe {
            ffi::Client_GetSubjectName(self.p(), index, n, b)
        })
    }

    /// Number of markers of `subject`.
    pub fn marker_count(&self, subject: &CStr) -> Result<u32, ViconError> {
        let mut o = ffi::COutput_GetMarkerCount::default();
        // SAFETY: valid client, NUL-terminated name, out pointer.
        unsafe { ffi::Client_GetMarkerCount(self.p(), subject.as_ptr(), &mut o) };
        check("Client_GetMarkerCount", o.Result).map(|()| o.MarkerCount)
    }

    /// Name of marker `index` of `subject`.
    pub fn marker_name(&self, subject: &CStr, index: u32) -> Result<String, ViconError> {
        // SAFETY: valid client, NUL-terminated name; buffer from `name`.
        Self::name("Client_GetMarkerName", |n, b| unsafe {
            ffi::Client_GetMarkerName(self.p(), subject.as_ptr(), index, n, b)
        })
    }

    /// Number of segments of `subject`.
    pub fn segment_count(&self, subject: &CStr) -> Result<u32, ViconError> {
        let mut o = ffi::COutput_GetSegmentCount::default();
        // SAFETY: valid client, NUL-terminated name, out pointer.
        unsafe { ffi::Client_GetSegmentCount(self.p(), subject.as_ptr(), &mut o) };
        check("Client_GetSegmentCount", o.Result).map(|()| o.SegmentCount)
    }

    /// Name of segment `index` of `subject`.
    pub fn segment_name(&self, subject: &CStr, index: u32) -> Result<String, ViconError> {
        // SAFETY: valid client, NUL-terminated name; buffer from `name`.
        Self::name("Client_GetSegmentName", |n, b| unsafe {
            ffi::Client_GetSegmentName(self.p(), subject.as_ptr(), index, n, b)
        })
    }

    /// A marker's global position (mm) and occluded flag.
    pub fn marker_global_translation(
        &self,
        subject: &CStr,
        marker: &CStr,
    ) -> Result<([f64; 3], bool), ViconError> {
        let mut o = ffi::COutput_GetMarkerGlobalTranslation::default();
        // SAFETY: valid client, NUL-terminated names, out pointer.
        unsafe {
            ffi::Client_GetMarkerGlobalTranslation(
                self.p(),
                subject.as_ptr(),
                marker.as_ptr(),
                &mut o,
            )
        };
        check("Client_GetMarkerGlobalTranslation", o.Result)?;
        Ok((o.Translation, o.Occluded != 0))
    }

    /// A segment's global translation (mm) and occluded flag.
    pub fn segment_global_translation(
        &self,
        subject: &CStr,
        segment: &CStr,
    ) -> Result<([f64; 3], bool), ViconError> {
        let mut o = ffi::COutput_GetSegmentGlobalTranslation::default();
        // SAFETY: valid client, NUL-terminated names, out pointer.
        unsafe {
            ffi::Client_GetSegmentGlobalTranslation(
                self.p(),
                subject.as_ptr(),
                segment.as_ptr(),
                &mut o,
            )
        };
        check("Client_GetSegmentGlobalTranslation", o.Result)?;
        Ok((o.Translation, o.Occluded != 0))
    }

    /// A segment's global rotation quaternion (x, y, z, w) and occluded flag.
    pub fn segment_global_rotation_quaternion(
        &self,
        subject: &CStr,
        segment: &CStr,
    ) -> Result<([f64; 4], bool), ViconError> {
        let mut o = ffi::COutput_GetSegmentGlobalRotationQuaternion::default();
        // SAFETY: valid client, NUL-terminated names, out pointer.
        unsafe {
            ffi::Client_GetSegmentGlobalRotationQuaternion(
                self.p(),
                subject.as_ptr(),
                segment.as_ptr(),
                &mut o,
            )
        };
        check("Client_GetSegmentGlobalRotationQuaternion", o.Result)?;
        Ok((o.Rotation, o.Occluded != 0))
    }

    /// Number of unlabeled markers.
    pub fn unlabeled_marker_count(&self) -> Result<u32, ViconError> {
        let mut o = ffi::COutput_GetUnlabeledMarkerCount::default();
        // SAFETY: valid client and out pointer.
        unsafe { ffi::Client_GetUnlabeledMarkerCount(self.p(), &mut o) };
        check("Client_GetUnlabeledMarkerCount", o.Result).map(|()| o.MarkerCount)
    }

    /// Position (mm) of unlabeled marker `index`.
    pub fn unlabeled_marker_translation(&self, index: u32) -> Result<[f64; 3], ViconError> {
        let mut o = ffi::COutput_GetUnlabeledMarkerGlobalTranslation::default();
        // SAFETY: valid client and out pointer.
        unsafe { ffi::Client_GetUnlabeledMarkerGlobalTranslation(self.p(), index, &mut o) };
        check("Client_GetUnlabeledMarkerGlobalTranslation", o.Result).map(|()| o.Translation)
    }
}

impl Drop for Client {
    fn drop(&mut self) {
        // SAFETY: the client is valid and destroyed exactly once, here; disconnecting first
        // joins the SDK's reader thread.
        unsafe {
            ffi::Client_Disconnect(self.p());
            ffi::Client_Destroy(self.p());
        }
    }
}
