//! The capture daemon: VICON and headset source adapters, time alignment, VR-to-VICON
//! calibration, the crash-safe take recorder and the control server for the consoles.
//!
//! Not built yet: the capture-daemon and hardware-bridge issues fill this crate. It holds no
//! code until then, so that nothing here pretends to work.
