//! The Vulkan instance and device a graphics-bound session needs (`XR_KHR_vulkan_enable2`),
//! created through the runtime so it can add the extensions it needs, on the system Vulkan
//! loader (`libvulkan.so.1`, dlopened by `ash`). Nothing is rendered: the device only exists
//! so that runtimes without `XR_MND_headless` give a session, and no window or surface is made.
//!
//! This is an FFI module.

#![allow(unsafe_code)]

use std::ffi::c_void;

use ash::vk;
use ash::vk::Handle as _;
use openxr as xr;

/// The Vulkan API version we ask for when the runtime allows it.
const WANTED: (u16, u16) = (1, 1);

/// The live Vulkan objects, destroyed device first, then instance, then the loader. It is the
/// session's drop guard, so the runtime never sees the device go before the session.
pub(super) struct VulkanDevice {
    device: Option<ash::Device>,
    instance: ash::Instance,
    physical: vk::PhysicalDevice,
    queue_family: u32,
    /// The physical device's name and Vulkan version, for the report.
    pub(super) description: String,
    _entry: ash::Entry,
}

impl Drop for VulkanDevice {
    fn drop(&mut self) {
        // SAFETY: both objects were created by us (through the runtime), nothing else owns
        // them, the session that used them is already destroyed, and the device goes first.
        unsafe {
            if let Some(d) = self.device.take() {
                d.destroy_device(None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// The Vulkan version to request: 1.1 clamped into the runtime's supported range.
fn api_version(req: &xr::vulkan::Requirements) -> u32 {
    let (lo, hi) = (req.min_api_version_supported, req.max_api_version_supported);
    let want = xr::Version::new(WANTED.0, WANTED.1, 0);
    let v = if want.into_raw() < lo.into_raw() {
        lo
    } else if want.into_raw() > hi.into_raw() {
        xr::Version::new(hi.major(), hi.minor(), 0)
    } else {
        want
    };
    vk::make_api_version(0, u32::from(v.major()), u32::from(v.minor()), 0)
}

fn instance_proc_addr(entry: &ash::Entry) -> xr::sys::platform::VkGetInstanceProcAddr {
    // SAFETY: `PFN_vkGetInstanceProcAddr` and OpenXR's `VkGetInstanceProcAddr` are the same C
    // function type; only the handle and return types are spelled differently (pointer-sized
    // handle, optional function pointer).
    unsafe { std::mem::transmute(entry.static_fn().get_instance_proc_addr) }
}

impl VulkanDevice {
    /// Creates the instance and the device of `system` through the runtime.
    pub(super) fn create(xr_inst: &xr::Instance, system: xr::SystemId) -> Result<Self, String> {
        // SAFETY: loads the system Vulkan loader, which defines the entry points ash resolves.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| {
            format!(
                "cannot load the Vulkan loader (libvulkan.so.1): {e}; install it with a driver \
                 (Debian: apt-get install libvulkan1 mesa-vulkan-drivers)"
            )
        })?;
        let req = xr_inst
            .graphics_requirements::<xr::Vulkan>(system)
            .map_err(|e| format!("xrGetVulkanGraphicsRequirements2KHR: {e}"))?;
        let gipa = instance_proc_addr(&entry);
        let app = vk::ApplicationInfo::default()
            .application_name(c"lingo-capture")
            .engine_name(c"lingo")
            .api_version(api_version(&req));
        let info = vk::InstanceCreateInfo::default().application_info(&app);
        // SAFETY: `info` (and `app`, which it points at) live across the call; the runtime
        // calls vkCreateInstance through `gipa` with it.
        let raw = unsafe {
            xr_inst.create_vulkan_instance(system, gipa, (&raw const info).cast::<c_void>())
        }
        .map_err(|e| format!("xrCreateVulkanInstanceKHR: {e}"))?
        .map_err(|r| {
            format!("xrCreateVulkanInstanceKHR: vkCreateInstance gave {}", vk::Result::from_raw(r))
        })?;
        // SAFETY: `raw` is the instance just created on this loader.
        let instance =
            unsafe { ash::Instance::load(entry.static_fn(), vk::Instance::from_raw(raw as u64)) };
        let mut dev = VulkanDevice {
            device: None,
            instance,
            physical: vk::PhysicalDevice::null(),
            queue_family: 0,
            description: String::new(),
            _entry: entry,
        };
        dev.pick_physical(xr_inst, system, raw)?;
        dev.create_device(xr_inst, system, gipa)?;
        Ok(dev)
    }

    /// Asks the runtime for its physical device and finds a graphics queue family on it.
    fn pick_physical(
        &mut self,
        xr_inst: &xr::Instance,
        system: xr::SystemId,
        raw: xr::sys::platform::VkInstance,
    ) -> Result<(), String> {
        // SAFETY: `raw` is the instance the runtime created for `system`.
        let phys = unsafe { xr_inst.vulkan_graphics_device(system, raw) }
            .map_err(|e| format!("xrGetVulkanGraphicsDevice2KHR: {e}"))?;
        self.physical = vk::PhysicalDevice::from_raw(phys as u64);
        // SAFETY: the physical device belongs to our instance.
        let (props, families) = unsafe {
            (
                self.instance.get_physical_device_properties(self.physical),
                self.instance.get_physical_device_queue_family_properties(self.physical),
            )
        };
        let name = props.device_name_as_c_str().map(|n| n.to_string_lossy().into_owned());
        let v = props.api_version;
        self.description = format!(
            "{} (Vulkan {}.{}.{})",
            name.unwrap_or_else(|_| "unnamed device".into()),
            vk::api_version_major(v),
            vk::api_version_minor(v),
            vk::api_version_patch(v)
        );
        let family = families.iter().position(|f| f.queue_flags.contains(vk::QueueFlags::GRAPHICS));
        self.queue_family = family.ok_or_else(|| {
            format!("the runtime's Vulkan device {} has no graphics queue", self.description)
        })? as u32;
        Ok(())
    }

    fn create_device(
        &mut self,
        xr_inst: &xr::Instance,
        system: xr::SystemId,
        gipa: xr::sys::platform::VkGetInstanceProcAddr,
    ) -> Result<(), String> {
        let priorities = [1.0f32];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(self.queue_family)
            .queue_priorities(&priorities)];
        let info = vk::DeviceCreateInfo::default().queue_create_infos(&queues);
        let phys = self.physical.as_raw() as xr::sys::platform::VkPhysicalDevice;
        // SAFETY: `info` and the arrays it points at live across the call; `phys` came from
        // xrGetVulkanGraphicsDevice2KHR for this instance.
        let raw = unsafe {
            xr_inst.create_vulkan_device(system, gipa, phys, (&raw const info).cast::<c_void>())
        }
        .map_err(|e| format!("xrCreateVulkanDeviceKHR: {e}"))?
        .map_err(|r| {
            format!("xrCreateVulkanDeviceKHR: vkCreateDevice gave {}", vk::Result::from_raw(r))
        })?;
        // SAFETY: `raw` is the device just created on our instance.
        let device =
            unsafe { ash::Device::load(self.instance.fp_v1_0(), vk::Device::from_raw(raw as u64)) };
        self.device = Some(device);
        Ok(())
    }

    /// The graphics binding of a session on this device (queue 0 of the graphics family).
    pub(super) fn binding(&self) -> xr::vulkan::SessionCreateInfo {
        xr::vulkan::SessionCreateInfo {
            instance: self.instance.handle().as_raw() as xr::sys::platform::VkInstance,
            physical_device: self.physical.as_raw() as xr::sys::platform::VkPhysicalDevice,
            device: self
                .device
                .as_ref()
                .map_or(std::ptr::null(), |d| d.handle().as_raw() as xr::sys::platform::VkDevice),
            queue_family_index: self.queue_family,
            queue_index: 0,
        }
    }
}
