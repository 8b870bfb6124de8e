//! `XR_KHR_vulkan_enable2`: the runtime makes the application's Vulkan instance and device
//! itself, through the application's `vkGetInstanceProcAddr` (so through the system Vulkan
//! loader, on Mesa's lavapipe in CI), picks the physical device (a CPU device when there is
//! one), remembers every handle, and later accepts only a session bound to exactly those.
//! Nothing is ever rendered on them. `LINGO_XR_NO_VULKAN=1` hides the extension.

#![allow(unsafe_code)]

use std::ffi::{CStr, c_char};

use ash::vk;
use ash::vk::Handle as _;
use openxr_sys as xr;
use xr::Handle as _;

use crate::ffi::{Runtime, guarded};

/// The Vulkan versions we claim to support (XR version encoding).
const VK_MIN: xr::Version = xr::Version::new(1, 0, 0);
const VK_MAX: xr::Version = xr::Version::new(1, 3, 0);

/// The Vulkan objects the runtime made for one instance.
#[derive(Debug, Clone, Default)]
pub(crate) struct VkObjects {
    /// The application's loader entry, saved at instance creation.
    gipa: Option<vk::PFN_vkGetInstanceProcAddr>,
    pub(crate) instance: u64,
    pub(crate) physical: u64,
    pub(crate) devices: Vec<u64>,
}

/// Whether the extension is offered.
pub(crate) fn offered() -> bool {
    std::env::var_os("LINGO_XR_NO_VULKAN").is_none()
}

fn to_vk_gipa(f: xr::platform::VkGetInstanceProcAddr) -> vk::PFN_vkGetInstanceProcAddr {
    // SAFETY: both are `vkGetInstanceProcAddr`'s C type, spelled with different handle and
    // return types of the same size and ABI (pointer-sized handle, optional function pointer).
    unsafe { std::mem::transmute(f) }
}

/// A Vulkan function by name from the application's loader.
fn vk_fn(
    gipa: vk::PFN_vkGetInstanceProcAddr,
    instance: u64,
    name: &CStr,
) -> vk::PFN_vkVoidFunction {
    // SAFETY: `gipa` is the loader's vkGetInstanceProcAddr; `instance` is null (global
    // functions) or an instance made through it; `name` is NUL-terminated.
    unsafe { gipa(vk::Instance::from_raw(instance), name.as_ptr()) }
}

/// The instance's state, or the error: unknown handle, lost, or the extension not enabled.
fn vulkan_instance(
    rt: &mut Runtime,
    instance: xr::Instance,
) -> Result<&mut crate::ffi::Inst, xr::Result> {
    let inst =
        rt.instances.get_mut(&instance.into_raw()).ok_or(xr::Result::ERROR_HANDLE_INVALID)?;
    if inst.lost {
        return Err(xr::Result::ERROR_INSTANCE_LOST);
    }
    if !inst.vulkan2 {
        return Err(xr::Result::ERROR_FUNCTION_UNSUPPORTED);
    }
    Ok(inst)
}

pub(crate) unsafe extern "system" fn get_graphics_requirements2(
    instance: xr::Instance,
    system_id: xr::SystemId,
    requirements: *mut xr::GraphicsRequirementsVulkanKHR,
) -> xr::Result {
    if requirements.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let inst = match vulkan_instance(rt, instance) {
            Ok(i) => i,
            Err(e) => return e,
        };
        if system_id.into_raw() != crate::ffi::SYSTEM_ID {
            return xr::Result::ERROR_SYSTEM_INVALID;
        }
        inst.requirements_queried = true;
        // SAFETY: checked non-null; the caller owns the struct.
        let r = unsafe { &mut *requirements };
        r.min_api_version_supported = VK_MIN;
        r.max_api_version_supported = VK_MAX;
        xr::Result::SUCCESS
    })
}

pub(crate) unsafe extern "system" fn create_vulkan_instance(
    instance: xr::Instance,
    create_info: *const xr::VulkanInstanceCreateInfoKHR,
    vulkan_instance_out: *mut xr::platform::VkInstance,
    vulkan_result: *mut xr::platform::VkResult,
) -> xr::Result {
    if create_info.is_null() || vulkan_instance_out.is_null() || vulkan_result.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*create_info };
    let (Some(gipa), false) = (info.pfn_get_instance_proc_addr, info.vulkan_create_info.is_null())
    else {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    };
    if info.ty != xr::VulkanInstanceCreateInfoKHR::TYPE
        || info.system_id.into_raw() != crate::ffi::SYSTEM_ID
    {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    let gipa = to_vk_gipa(gipa);
    guarded(|rt| {
        let inst = match vulkan_instance(rt, instance) {
            Ok(i) => i,
            Err(e) => return e,
        };
        let Some(create) = vk_fn(gipa, 0, c"vkCreateInstance") else {
            return xr::Result::ERROR_RUNTIME_FAILURE;
        };
        // SAFETY: the pointer was returned for vkCreateInstance, so it has that type.
        let create: vk::PFN_vkCreateInstance = unsafe { std::mem::transmute(create) };
        let mut handle = vk::Instance::null();
        // SAFETY: the application's VkInstanceCreateInfo and allocator, valid for this call,
        // as the extension requires; `handle` is writable.
        let r = unsafe {
            create(info.vulkan_create_info.cast(), info.vulkan_allocator.cast(), &mut handle)
        };
        // SAFETY: both out pointers checked non-null above.
        unsafe {
            *vulkan_result = r.as_raw();
            *vulkan_instance_out = handle.as_raw() as xr::platform::VkInstance;
        }
        if r == vk::Result::SUCCESS {
            inst.vk = Some(VkObjects {
                gipa: Some(gipa),
                instance: handle.as_raw(),
                ..VkObjects::default()
            });
        } else {
            eprintln!("lingo-xr-runtime: vkCreateInstance gave {r}");
        }
        xr::Result::SUCCESS
    })
}

/// The physical device to use: a CPU one (lavapipe) when there is one, else the first.
fn pick_physical(objs: &VkObjects) -> Option<u64> {
    let gipa = objs.gipa?;
    let static_fn = ash::StaticFn { get_instance_proc_addr: gipa };
    // SAFETY: `objs.instance` is a live instance made through `gipa`.
    let instance =
        unsafe { ash::Instance::load(&static_fn, vk::Instance::from_raw(objs.instance)) };
    // SAFETY: as above; the instance's own functions.
    let devices = unsafe { instance.enumerate_physical_devices() }.ok()?;
    let cpu = devices.iter().find(|d| {
        // SAFETY: `d` was enumerated from this instance.
        let p = unsafe { instance.get_physical_device_properties(**d) };
        p.device_type == vk::PhysicalDeviceType::CPU
    });
    cpu.or(devices.first()).map(|d| d.as_raw())
}

pub(crate) unsafe extern "system" fn get_graphics_device2(
    instance: xr::Instance,
    get_info: *const xr::VulkanGraphicsDeviceGetInfoKHR,
    physical_out: *mut xr::platform::VkPhysicalDevice,
) -> xr::Result {
    if get_info.is_null() || physical_out.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*get_info };
    guarded(|rt| {
        let inst = match vulkan_instance(rt, instance) {
            Ok(i) => i,
            Err(e) => return e,
        };
        let Some(objs) = inst.vk.as_mut().filter(|o| o.instance == info.vulkan_instance as u64)
        else {
            eprintln!(
                "lingo-xr-runtime: xrGetVulkanGraphicsDevice2KHR: not the VkInstance we made"
            );
            return xr::Result::ERROR_VALIDATION_FAILURE;
        };
        let Some(physical) = pick_physical(objs) else {
            eprintln!("lingo-xr-runtime: the Vulkan instance has no physical device");
            return xr::Result::ERROR_RUNTIME_FAILURE;
        };
        objs.physical = physical;
        // SAFETY: checked non-null above.
        unsafe { *physical_out = physical as xr::platform::VkPhysicalDevice };
        xr::Result::SUCCESS
    })
}

pub(crate) unsafe extern "system" fn create_vulkan_device(
    instance: xr::Instance,
    create_info: *const xr::VulkanDeviceCreateInfoKHR,
    device_out: *mut xr::platform::VkDevice,
    vulkan_result: *mut xr::platform::VkResult,
) -> xr::Result {
    if create_info.is_null() || device_out.is_null() || vulkan_result.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    // SAFETY: checked non-null; valid for the call.
    let info = unsafe { &*create_info };
    if info.ty != xr::VulkanDeviceCreateInfoKHR::TYPE || info.vulkan_create_info.is_null() {
        return xr::Result::ERROR_VALIDATION_FAILURE;
    }
    guarded(|rt| {
        let inst = match vulkan_instance(rt, instance) {
            Ok(i) => i,
            Err(e) => return e,
        };
        let physical = info.vulkan_physical_device as u64;
        let Some(objs) = inst.vk.as_mut().filter(|o| o.physical != 0 && o.physical == physical)
        else {
            eprintln!(
                "lingo-xr-runtime: xrCreateVulkanDeviceKHR: not the VkPhysicalDevice we chose"
            );
            return xr::Result::ERROR_VALIDATION_FAILURE;
        };
        let create = objs.gipa.and_then(|g| vk_fn(g, objs.instance, c"vkCreateDevice"));
        let Some(create) = create else { return xr::Result::ERROR_RUNTIME_FAILURE };
        // SAFETY: the pointer was returned for vkCreateDevice, so it has that type.
        let create: vk::PFN_vkCreateDevice = unsafe { std::mem::transmute(create) };
        let mut device = vk::Device::null();
        // SAFETY: the application's create info and allocator, valid for the call; the
        // physical device belongs to the instance the function came from.
        let r = unsafe {
            create(
                vk::PhysicalDevice::from_raw(physical),
                info.vulkan_create_info.cast(),
                info.vulkan_allocator.cast(),
                &mut device,
            )
        };
        // SAFETY: both out pointers checked non-null above.
        unsafe {
            *vulkan_result = r.as_raw();
            *device_out = device.as_raw() as xr::platform::VkDevice;
        }
        if r == vk::Result::SUCCESS {
            objs.devices.push(device.as_raw());
        } else {
            eprintln!("lingo-xr-runtime: vkCreateDevice gave {r}");
        }
        xr::Result::SUCCESS
    })
}

/// Checks a session's `next` chain: `Ok(true)` for a Vulkan binding naming the objects we made,
/// `Ok(false)` for no binding, or the error to return.
///
/// # Safety
/// `next` must be null or a valid chain of input structs (each starting with `ty`, `next`).
pub(crate) unsafe fn check_binding(
    inst: &crate::ffi::Inst,
    mut next: *const c_char,
) -> Result<bool, xr::Result> {
    while !next.is_null() {
        // SAFETY: the caller guarantees a valid chain of structs starting with ty/next.
        let base = unsafe { &*next.cast::<xr::BaseInStructure>() };
        if base.ty == xr::StructureType::GRAPHICS_BINDING_VULKAN_KHR {
            // SAFETY: `ty` says this is an XrGraphicsBindingVulkanKHR.
            let b = unsafe { &*next.cast::<xr::GraphicsBindingVulkanKHR>() };
            if !inst.requirements_queried {
                return Err(xr::Result::ERROR_GRAPHICS_REQUIREMENTS_CALL_MISSING);
            }
            let ok = inst.vk.as_ref().is_some_and(|o| {
                o.instance == b.instance as u64
                    && o.physical == b.physical_device as u64
                    && o.devices.contains(&(b.device as u64))
            });
            if !ok {
                eprintln!(
                    "lingo-xr-runtime: the session's Vulkan binding names objects we did not make"
                );
                return Err(xr::Result::ERROR_GRAPHICS_DEVICE_INVALID);
            }
            return Ok(true);
        }
        next = base.next.cast();
    }
    Ok(false)
}
