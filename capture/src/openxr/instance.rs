//! Instance creation and the runtime's extension list, through the loader's raw entry points:
//! the source needs each extension's name and version (for the console report) and must
//! destroy an instance whose function tables did not load (the loader allows one per process).
//!
//! This is an FFI module.

#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char};

use openxr as xr;

/// The extensions the runtime offers, as (name, spec version), in the runtime's order.
pub(super) fn extension_properties(
    entry: &xr::Entry,
) -> Result<Vec<(String, u32)>, xr::sys::Result> {
    let enumerate = entry.fp().enumerate_instance_extension_properties;
    let mut count = 0u32;
    // SAFETY: a null layer name and a zero capacity ask for the count only; `count` is writable.
    let r = unsafe { enumerate(std::ptr::null(), 0, &mut count, std::ptr::null_mut()) };
    if r.into_raw() < 0 {
        return Err(r);
    }
    let blank = xr::sys::ExtensionProperties {
        ty: xr::sys::ExtensionProperties::TYPE,
        next: std::ptr::null_mut(),
        extension_name: [0; xr::sys::MAX_EXTENSION_NAME_SIZE],
        extension_version: 0,
    };
    let mut props = vec![blank; count as usize];
    // SAFETY: `props` holds `count` initialised elements with their type set, as the call needs.
    let r = unsafe { enumerate(std::ptr::null(), count, &mut count, props.as_mut_ptr()) };
    if r.into_raw() < 0 {
        return Err(r);
    }
    props.truncate(count as usize);
    Ok(props
        .iter()
        .map(|p| {
            let bytes: Vec<u8> =
                p.extension_name.iter().take_while(|c| **c != 0).map(|c| *c as u8).collect();
            (String::from_utf8_lossy(&bytes).into_owned(), p.extension_version)
        })
        .collect())
}

/// The application info every instance carries.
fn application_info() -> xr::sys::ApplicationInfo {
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
            *d = b as c_char;
        }
    }
    app
}

/// Creates the instance (OpenXR 1.0) with the extensions `names` (which `exts` mirrors) and
/// loads its function tables. Unlike `Entry::create_instance`, a failure after the runtime
/// created the instance destroys it again: the loader allows one instance per process, so a
/// leaked one would make every reconnect fail with `XR_ERROR_LIMIT_REACHED`.
pub(super) fn create_instance(
    entry: &xr::Entry,
    names: &[&CStr],
    exts: &xr::ExtensionSet,
) -> Result<xr::Instance, xr::sys::Result> {
    use xr::sys::Handle as _;
    let owned: Vec<CString> = names.iter().map(|n| (*n).to_owned()).collect();
    let ptrs: Vec<*const c_char> = owned.iter().map(|n| n.as_ptr()).collect();
    let info = xr::sys::InstanceCreateInfo {
        ty: xr::sys::InstanceCreateInfo::TYPE,
        next: std::ptr::null(),
        create_flags: xr::sys::InstanceCreateFlags::EMPTY,
        application_info: application_info(),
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
    loaded.inspect_err(|_| destroy_raw(entry, handle))
}

/// Destroys an instance no wrapper owns.
fn destroy_raw(entry: &xr::Entry, handle: xr::sys::Instance) {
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
}
