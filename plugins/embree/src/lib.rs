//! `grsh-embree`: grsh's own bindings to Intel Embree 4 and the engine [`Accelerator`] built
//! on them.
//!
//! # What this crate owns
//!
//! * The only Embree FFI in the tree: [`sys`] declares, by hand, the subset of the Embree 4
//!   C API that grsh uses, for the 4.3+/4.4 ABI (one instance level, min-width off,
//!   instance arrays on; a library without them is detected and also works), with
//!   compile-time size and offset assertions. The published
//!   `embree4-sys` crate binds 4.2 headers and lets a 4.4 library write past its structs, so
//!   it is not used.
//! * A small safe layer: [`Device`] (one `RTCDevice` with an error callback; every Embree
//!   error becomes [`EngineError::Backend`] with `backend: "embree"`), reference-counted
//!   handles released on every path, and Embree user-geometry callbacks that drive the
//!   engine's [`CustomGeometry`] without ever unwinding into C.
//! * [`EmbreeAccelerator`] (registered by [`EmbreePlugin`] under the name `"embree"`): one
//!   committed Embree scene per prototype, a top-level scene with one Embree instance per
//!   [`grsh_engine::InstanceDesc`], and the resulting [`EmbreeScene`] as a
//!   [`TraceableScene`] that all tracing threads share.
//!
//! How geometry maps: triangle meshes to `RTC_GEOMETRY_TYPE_TRIANGLE`; sphere sets to
//! `RTC_GEOMETRY_TYPE_SPHERE_POINT` (exact spheres); curve sets to
//! `RTC_GEOMETRY_TYPE_ROUND_LINEAR_CURVE` with explicit neighbour flags, so strands join
//! smoothly inside and end with round caps; custom geometry to `RTC_GEOMETRY_TYPE_USER`.
//! [`Hit::part`] is the triangle, sphere, curve segment (counted over all strands in order)
//! or custom part; [`Hit::instance`] indexes [`SceneGeometry::instances`] either way;
//! [`Hit::normal`] is Embree's geometric normal in world space (for instanced prototypes
//! carried from object space with the instance's inverse-transpose matrix);
//! [`Hit::shading_normal`] is the same for everything but smooth triangle meshes, where it
//! is the mesh's vertex normals interpolated at the hit's barycentric `u, v` (Embree's
//! convention: `p = (1 − u − v)·v0 + u·v1 + v·v2`), carried to world space the same way.
//!
//! # What it must not import
//!
//! No other grsh plugin and no other FFI crate: it depends on `grsh-engine` alone (plus the
//! standard library, no `libc`), and links the Embree 4 shared library that `build.rs`
//! finds (`EMBREE_DIR`, pkg-config `embree4`, or the cache `scripts/fetch-embree.sh` fills).
//!
//! # Parameters
//!
//! | name | kind | default | meaning |
//! |------|------|---------|---------|
//! | *(none)* | | | The accelerator has no user-facing parameters. |
//!
//! # Failure modes
//!
//! Invalid input (out-of-range indices, non-finite points, negative radii, unknown
//! prototypes, singular or projective instance transforms) is [`EngineError::InvalidScene`];
//! anything Embree reports is [`EngineError::Backend`]. A [`CustomGeometry`] whose `bounds`
//! panics or is not finite fails the build; one whose `intersect` panics reports a miss for
//! that ray (the panic hook still prints the message). No panic crosses into Embree. Rays
//! that cannot hit (zero or non-finite direction, empty segment) miss without calling
//! Embree. Embree's round linear curves miss rays within about 3·10⁻⁴ rad of parallel to a
//! segment (end caps seen exactly end-on included).
//!
//! # Threads
//!
//! [`Accelerator::prepare_thread`] sets FTZ/DAZ (MXCSR |= 0x8040) on x86-64, as Embree asks
//! of every thread that traces. Tracing is allocation-free per ray.

pub mod rate;
pub mod sys;

use std::cell::RefCell;
use std::ffi::{c_char, c_void, CStr};
use std::fmt;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use grsh_engine::glam::{Mat3, Mat4, Vec3, Vec4};
use grsh_engine::{
    Aabb, Accelerator, CurveSet, CustomGeometry, EngineError, Geometry, Hit, Plugin, Ray, Registry, Result,
    SceneGeometry, SphereSet, TraceableScene, TriangleMesh,
};

/// The `backend` of every [`EngineError::Backend`] this crate returns.
pub const BACKEND: &str = "embree";

fn backend_error(message: impl Into<String>) -> EngineError {
    EngineError::Backend { backend: BACKEND, message: message.into() }
}

fn invalid_scene(message: String) -> EngineError {
    EngineError::InvalidScene(message)
}

// ---- errors reported by Embree's callback -------------------------------------------------

struct PendingError {
    device: usize,
    code: sys::RTCError,
    message: String,
}

thread_local! {
    /// Embree calls the error function on the thread whose API call failed, so a
    /// thread-local list keeps concurrent builds on different threads apart.
    static PENDING: RefCell<Vec<PendingError>> = const { RefCell::new(Vec::new()) };
}

/// Keeps a thread that never checks (e.g. one that only traces) from growing the list.
const MAX_PENDING: usize = 16;

unsafe extern "C" fn on_embree_error(user_ptr: *mut c_void, code: sys::RTCError, message: *const c_char) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        let text = if message.is_null() {
            String::new()
        } else {
            // SAFETY: Embree passes a NUL-terminated string valid for the call.
            unsafe { CStr::from_ptr(message) }.to_string_lossy().into_owned()
        };
        let _ = PENDING.try_with(|pending| {
            if let Ok(mut pending) = pending.try_borrow_mut() {
                if pending.len() < MAX_PENDING {
                    pending.push(PendingError { device: user_ptr as usize, code, message: text });
                }
            }
        });
    }));
}

fn take_pending(device: usize) -> Vec<String> {
    PENDING
        .try_with(|pending| {
            let mut pending = pending.borrow_mut();
            let mut mine = Vec::new();
            pending.retain(|e| {
                if e.device == device {
                    let name = sys::error_name(e.code);
                    mine.push(if e.message.is_empty() { name.to_string() } else { format!("{name}: {}", e.message) });
                    false
                } else {
                    true
                }
            });
            mine
        })
        .unwrap_or_default()
}

fn version_string(v: isize) -> String {
    format!("{}.{}.{}", v / 10000, (v / 100) % 100, v % 100)
}

// ---- device ---------------------------------------------------------------------------------

/// One Embree device (`RTCDevice`) with an error callback installed.
///
/// Embree errors are collected per thread; [`Device::check`] turns those raised on the
/// calling thread since the last check into an [`EngineError::Backend`].
pub struct Device {
    raw: sys::RTCDevice,
    version: u32,
    instance_arrays: bool,
}

// SAFETY: Embree devices may be used from any thread; creating and releasing objects on
// one device from several threads is allowed by the API.
unsafe impl Send for Device {}
// SAFETY: as above; `Device` exposes no interior state of its own.
unsafe impl Sync for Device {}

impl fmt::Debug for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Device").field("version", &self.version).finish_non_exhaustive()
    }
}

impl Device {
    /// Creates a device with Embree's default configuration (all hardware threads for
    /// builds, the best ISA the CPU has).
    pub fn new() -> Result<Device> {
        // SAFETY: a null config string selects the defaults.
        let raw = unsafe { sys::rtcNewDevice(std::ptr::null()) };
        if raw.is_null() {
            // SAFETY: passing NULL asks for the error of a failed device construction.
            let code = unsafe { sys::rtcGetDeviceError(std::ptr::null_mut()) };
            return Err(backend_error(format!("cannot create an Embree device: {}", sys::error_name(code))));
        }
        // SAFETY: `raw` is a live device; the callback never unwinds and ignores the pointer
        // except as a key.
        unsafe { sys::rtcSetDeviceErrorFunction(raw, Some(on_embree_error), raw as *mut c_void) };
        // SAFETY: `raw` is a live device.
        let version = unsafe { sys::rtcGetDeviceProperty(raw, sys::RTC_DEVICE_PROPERTY_VERSION) };
        let mut device = Device { raw, version: u32::try_from(version).unwrap_or(0), instance_arrays: false };
        device.check("creating the Embree device")?;
        if version < 40000 {
            return Err(backend_error(format!(
                "the linked Embree is version {}, but grsh-embree binds the Embree 4 API",
                version_string(version)
            )));
        }
        // Whether the library was built with instance arrays, i.e. whether its hits carry
        // `instPrimID`: only such a library accepts this geometry type.
        // SAFETY: the device is live; an unsupported type only raises an Embree error.
        let probe = unsafe { sys::rtcNewGeometry(raw, sys::RTC_GEOMETRY_TYPE_INSTANCE_ARRAY) };
        if probe.is_null() {
            device.clear_errors();
        } else {
            device.instance_arrays = true;
            // SAFETY: we own the only reference.
            unsafe { sys::rtcReleaseGeometry(probe) };
        }
        Ok(device)
    }

    /// The raw handle, for code that calls [`sys`] directly (tests, benchmarks).
    pub fn raw(&self) -> sys::RTCDevice {
        self.raw
    }

    /// `rtcGetDeviceProperty(VERSION)`, e.g. 40400 for 4.4.0.
    pub fn version(&self) -> u32 {
        self.version
    }

    /// Whether the library was built with instance arrays (`RTC_GEOMETRY_INSTANCE_ARRAY`),
    /// so that its hits and query contexts carry `instPrimID` (true for Embree 4.3+ built
    /// with defaults, and for the 4.4.0 that `scripts/fetch-embree.sh` fetches).
    pub fn has_instance_arrays(&self) -> bool {
        self.instance_arrays
    }

    /// A device property (`rtcGetDeviceProperty`).
    pub fn property(&self, prop: sys::RTCDeviceProperty) -> isize {
        // SAFETY: the device is live; unknown properties only raise an Embree error.
        unsafe { sys::rtcGetDeviceProperty(self.raw, prop) }
    }

    /// Returns the first Embree error raised on this thread for this device since the
    /// last check (or the last [`Device::clear_errors`]), as an [`EngineError::Backend`]
    /// whose message starts with `what`, and clears it.
    pub fn check(&self, what: &str) -> Result<()> {
        // SAFETY: the device is live; this reads and clears this thread's error code.
        let code = unsafe { sys::rtcGetDeviceError(self.raw) };
        let messages = take_pending(self.raw as usize);
        if code == sys::RTC_ERROR_NONE && messages.is_empty() {
            return Ok(());
        }
        let detail = if messages.is_empty() { sys::error_name(code).to_string() } else { messages.join("; ") };
        Err(backend_error(format!("{what}: {detail}")))
    }

    /// Forgets errors raised on this thread so far (e.g. by earlier, unchecked calls).
    pub fn clear_errors(&self) {
        let _ = self.check("");
    }

    fn new_scene(&self, what: &str) -> Result<SceneHandle> {
        // SAFETY: the device is live.
        let raw = unsafe { sys::rtcNewScene(self.raw) };
        if raw.is_null() {
            self.check(what)?;
            return Err(backend_error(format!("{what}: rtcNewScene returned NULL")));
        }
        Ok(SceneHandle(raw))
    }

    fn new_geometry(&self, kind: sys::RTCGeometryType, what: &str) -> Result<GeometryHandle> {
        // SAFETY: the device is live; an unknown kind only raises an Embree error.
        let raw = unsafe { sys::rtcNewGeometry(self.raw, kind) };
        if raw.is_null() {
            self.check(what)?;
            return Err(backend_error(format!("{what}: rtcNewGeometry returned NULL")));
        }
        Ok(GeometryHandle(raw))
    }

    /// Makes a new Embree-owned buffer (padded as Embree needs for 16-byte loads past the
    /// last element) and copies `items` into it.
    fn new_buffer<T: Copy>(
        &self,
        geometry: &GeometryHandle,
        kind: sys::RTCBufferType,
        format: sys::RTCFormat,
        items: impl ExactSizeIterator<Item = T>,
        what: &str,
    ) -> Result<()> {
        let count = items.len();
        // SAFETY: the geometry is live and not yet committed.
        let ptr = unsafe { sys::rtcSetNewGeometryBuffer(geometry.0, kind, 0, format, size_of::<T>(), count) };
        self.check(what)?;
        if ptr.is_null() {
            return Err(backend_error(format!("{what}: rtcSetNewGeometryBuffer returned NULL")));
        }
        let ptr = ptr as *mut T;
        debug_assert!(ptr.is_aligned());
        for (i, item) in items.enumerate().take(count) {
            // SAFETY: Embree allocated `count` items of `size_of::<T>()` bytes, at least
            // 16-byte aligned.
            unsafe { ptr.add(i).write(item) };
        }
        Ok(())
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: we own one reference; scenes hold an `Arc<Device>`, so none outlive it.
        unsafe { sys::rtcReleaseDevice(self.raw) };
        let _ = take_pending(self.raw as usize);
    }
}

/// Owns one reference to an `RTCScene`.
struct SceneHandle(sys::RTCScene);

// SAFETY: a committed Embree scene may be queried from any number of threads at once and
// released from any thread; uncommitted scenes never leave the building thread.
unsafe impl Send for SceneHandle {}
// SAFETY: as above.
unsafe impl Sync for SceneHandle {}

impl Drop for SceneHandle {
    fn drop(&mut self) {
        // SAFETY: the handle is non-null and we own one reference.
        unsafe { sys::rtcReleaseScene(self.0) };
    }
}

/// Owns one reference to an `RTCGeometry`; released once attached (the scene keeps its own).
struct GeometryHandle(sys::RTCGeometry);

impl Drop for GeometryHandle {
    fn drop(&mut self) {
        // SAFETY: the handle is non-null and we own one reference.
        unsafe { sys::rtcReleaseGeometry(self.0) };
    }
}

// ---- FTZ / DAZ -------------------------------------------------------------------------------

/// Sets flush-to-zero and denormals-are-zero on this thread (MXCSR |= 0x8040), as Embree
/// recommends for every thread that traces. A no-op off x86-64.
pub fn enable_flush_denormals() {
    #[cfg(target_arch = "x86_64")]
    #[allow(deprecated)]
    // SAFETY: only sets the FTZ and DAZ bits of this thread's MXCSR.
    unsafe {
        use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
        _mm_setcsr(_mm_getcsr() | 0x8040);
    }
}

/// Whether FTZ and DAZ are both set on this thread (always `false` off x86-64).
pub fn flush_denormals_enabled() -> bool {
    #[cfg(target_arch = "x86_64")]
    #[allow(deprecated)]
    {
        // SAFETY: reading MXCSR has no side effects.
        unsafe { std::arch::x86_64::_mm_getcsr() & 0x8040 == 0x8040 }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

// ---- user geometry ---------------------------------------------------------------------------

/// The boxes give Embree's callbacks addresses that stay put while the list grows.
#[allow(clippy::vec_box)]
type UserData = Vec<Box<UserGeometry>>;

/// What an Embree user geometry's user pointer points at; boxed, owned by the scene.
struct UserGeometry {
    geometry: Arc<dyn CustomGeometry>,
    /// Set when a bounds callback panicked or returned non-finite bounds.
    bad_bounds: AtomicBool,
    /// Whether hits have an `instPrimID` to fill (see [`Device::has_instance_arrays`]).
    inst_prim_id: bool,
}

/// A box Embree treats as invalid, so the primitive is left out of the BVH.
const SKIPPED_BOUNDS: sys::RTCBounds = sys::RTCBounds {
    lower_x: f32::NAN,
    lower_y: f32::NAN,
    lower_z: f32::NAN,
    align0: 0.0,
    upper_x: f32::NAN,
    upper_y: f32::NAN,
    upper_z: f32::NAN,
    align1: 0.0,
};

unsafe extern "C" fn user_bounds(args: *const sys::RTCBoundsFunctionArguments) {
    // SAFETY: Embree passes valid arguments; `bounds_o` is writable.
    let args = unsafe { &*args };
    // SAFETY: as above.
    let out = unsafe { &mut *args.bounds_o };
    *out = SKIPPED_BOUNDS;
    // SAFETY: the user pointer is the boxed `UserGeometry` the scene keeps alive.
    let user = unsafe { &*(args.geometryUserPtr as *const UserGeometry) };
    let result = catch_unwind(AssertUnwindSafe(|| user.geometry.bounds(args.primID as usize)));
    match result {
        Ok(b) if b.is_empty() => {} // a part with nothing in it: leave it out
        Ok(b) if b.min.is_finite() && b.max.is_finite() => {
            *out = sys::RTCBounds {
                lower_x: b.min.x,
                lower_y: b.min.y,
                lower_z: b.min.z,
                align0: 0.0,
                upper_x: b.max.x,
                upper_y: b.max.y,
                upper_z: b.max.z,
                align1: 0.0,
            };
        }
        _ => user.bad_bounds.store(true, Ordering::Relaxed),
    }
}

/// Reads ray `i` of an N-wide packet: origin, direction, tnear, tfar.
///
/// # Safety
/// `ray` points to a packet of `n > i` rays.
#[inline(always)]
unsafe fn read_ray(ray: *mut sys::RTCRayN, n: u32, i: u32) -> (Vec3, Vec3, f32, f32) {
    // SAFETY: the caller guarantees the packet.
    unsafe {
        (
            Vec3::new(*sys::RTCRayN_org_x(ray, n, i), *sys::RTCRayN_org_y(ray, n, i), *sys::RTCRayN_org_z(ray, n, i)),
            Vec3::new(*sys::RTCRayN_dir_x(ray, n, i), *sys::RTCRayN_dir_y(ray, n, i), *sys::RTCRayN_dir_z(ray, n, i)),
            *sys::RTCRayN_tnear(ray, n, i),
            *sys::RTCRayN_tfar(ray, n, i),
        )
    }
}

fn accept(hit: Option<grsh_engine::CustomHit>, tnear: f32, tfar: f32) -> Option<grsh_engine::CustomHit> {
    hit.filter(|h| h.t >= tnear && h.t <= tfar && h.normal.is_finite())
}

unsafe extern "C" fn user_intersect(args: *const sys::RTCIntersectFunctionNArguments) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: Embree passes valid arguments for the duration of the call.
        let a = unsafe { &*args };
        // SAFETY: the user pointer is the boxed `UserGeometry` the scene keeps alive.
        let user = unsafe { &*(a.geometryUserPtr as *const UserGeometry) };
        let n = a.N;
        // The instance being traversed: Embree leaves copying it into the hit to us. The
        // `instPrimID` word exists only in libraries built with instance arrays.
        let (inst, inst_prim) = if a.context.is_null() {
            (sys::RTC_INVALID_GEOMETRY_ID, sys::RTC_INVALID_GEOMETRY_ID)
        } else {
            // SAFETY: non-null context pointers are valid for the call; `instPrimID` is
            // read only where the library's context has it.
            unsafe {
                let context = a.context;
                ((*context).instID[0], if user.inst_prim_id { (*context).instPrimID[0] } else { 0 })
            }
        };
        let ray = sys::RTCRayHitN_RayN(a.rayhit, n);
        // SAFETY: `rayhit` is a packet of `n` rays.
        let hit = unsafe { sys::RTCRayHitN_HitN(a.rayhit, n) };
        for i in 0..n {
            // SAFETY: `valid` has `n` entries; the packet has `n` rays and hits.
            unsafe {
                if *a.valid.add(i as usize) == 0 {
                    continue;
                }
                let (org, dir, tnear, tfar) = read_ray(ray, n, i);
                let Some(h) = accept(user.geometry.intersect(a.primID as usize, org, dir, tnear, tfar), tnear, tfar)
                else {
                    continue;
                };
                *sys::RTCRayN_tfar(ray, n, i) = h.t;
                *sys::RTCHitN_Ng_x(hit, n, i) = h.normal.x;
                *sys::RTCHitN_Ng_y(hit, n, i) = h.normal.y;
                *sys::RTCHitN_Ng_z(hit, n, i) = h.normal.z;
                *sys::RTCHitN_u(hit, n, i) = 0.0;
                *sys::RTCHitN_v(hit, n, i) = 0.0;
                *sys::RTCHitN_primID(hit, n, i) = a.primID;
                *sys::RTCHitN_geomID(hit, n, i) = a.geomID;
                *sys::RTCHitN_instID(hit, n, i, 0) = inst;
                if user.inst_prim_id {
                    *sys::RTCHitN_instPrimID(hit, n, i, 0) = inst_prim;
                }
            }
        }
    }));
}

unsafe extern "C" fn user_occluded(args: *const sys::RTCOccludedFunctionNArguments) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: Embree passes valid arguments for the duration of the call.
        let a = unsafe { &*args };
        // SAFETY: the user pointer is the boxed `UserGeometry` the scene keeps alive.
        let user = unsafe { &*(a.geometryUserPtr as *const UserGeometry) };
        let n = a.N;
        for i in 0..n {
            // SAFETY: `valid` has `n` entries; the packet has `n` rays.
            unsafe {
                if *a.valid.add(i as usize) == 0 {
                    continue;
                }
                let (org, dir, tnear, tfar) = read_ray(a.ray, n, i);
                if accept(user.geometry.intersect(a.primID as usize, org, dir, tnear, tfar), tnear, tfar).is_some() {
                    *sys::RTCRayN_tfar(a.ray, n, i) = f32::NEG_INFINITY;
                }
            }
        }
    }));
}

// ---- the accelerator -------------------------------------------------------------------------

/// Registers [`EmbreeAccelerator`].
#[derive(Clone, Copy, Debug, Default)]
pub struct EmbreePlugin;

impl Plugin for EmbreePlugin {
    fn name(&self) -> &'static str {
        "embree"
    }

    fn build(&self, registry: &mut Registry) -> Result<()> {
        registry.register_accelerator(EmbreeAccelerator::new())
    }
}

/// Builds [`EmbreeScene`]s. Creates its Embree device on first use and reuses it.
#[derive(Default)]
pub struct EmbreeAccelerator {
    device: OnceLock<std::result::Result<Arc<Device>, String>>,
}

impl fmt::Debug for EmbreeAccelerator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("EmbreeAccelerator").field("device", &self.device.get()).finish()
    }
}

impl EmbreeAccelerator {
    pub fn new() -> EmbreeAccelerator {
        EmbreeAccelerator::default()
    }

    /// The shared device, created on first call; a failure to create it is remembered.
    pub fn device(&self) -> Result<Arc<Device>> {
        self.device
            .get_or_init(|| {
                Device::new().map(Arc::new).map_err(|e| match e {
                    EngineError::Backend { message, .. } => message,
                    other => other.to_string(),
                })
            })
            .clone()
            .map_err(backend_error)
    }

    /// Builds the scene; the typed form of [`Accelerator::build`].
    pub fn build_scene(&self, geometry: &SceneGeometry) -> Result<EmbreeScene> {
        let device = self.device()?;
        device.clear_errors();
        let mut user_data = Vec::new();
        let mut prototypes = Vec::with_capacity(geometry.prototypes.len());
        // Prototypes drawn by one instance whose transform Embree's primitive can take
        // go straight into the top-level scene, in world space: one BVH over all of
        // them instead of a BVH of instance boxes, each with its own BVH below. In a
        // head of hair the two overlap everywhere, so a ray entered both; flattened,
        // the ball scene of `grsh bench pbr` (a sphere and 8,000 strands) renders 16 %
        // faster (64 spp: 4.77 s against 5.68 s, machine otherwise idle). Prototypes
        // shared by several instances stay instanced, so memory does not grow.
        let mut uses = vec![0usize; geometry.prototypes.len()];
        for instance in &geometry.instances {
            if let Some(n) = uses.get_mut(instance.prototype) {
                *n += 1;
            }
        }
        let mut flat: Vec<Option<GeometryHandle>> = Vec::with_capacity(geometry.instances.len());
        let mut flattened = vec![false; geometry.prototypes.len()];
        for instance in &geometry.instances {
            let p = instance.prototype;
            let g = match geometry.prototypes.get(p) {
                Some(prototype) if uses[p] == 1 => world_geometry(&device, p, prototype, &instance.world_from_object)?,
                _ => None,
            };
            if g.is_some() {
                flattened[p] = true;
            }
            flat.push(g);
        }
        for (index, prototype) in geometry.prototypes.iter().enumerate() {
            if flattened[index] {
                prototypes.push(None);
                continue;
            }
            prototypes.push(build_prototype(&device, index, prototype, &mut user_data)?);
        }

        if geometry.instances.len() >= sys::RTC_INVALID_GEOMETRY_ID as usize {
            return Err(invalid_scene(format!(
                "{} instances are more than Embree can address",
                geometry.instances.len()
            )));
        }
        let top = device.new_scene("creating the top-level scene")?;
        let mut normal_from_object = Vec::with_capacity(geometry.instances.len());
        // Smooth meshes per instance: the hit's u, v interpolate their vertex normals.
        let smooth: Vec<Option<Arc<TriangleMesh>>> = geometry
            .instances
            .iter()
            .map(|inst| match geometry.prototypes.get(inst.prototype) {
                Some(Geometry::Triangles(m)) if m.is_smooth() => Some(m.clone()),
                _ => None,
            })
            .collect();
        let mut attached = 0usize;
        for (i, instance) in geometry.instances.iter().enumerate() {
            let Some(child) = prototypes.get(instance.prototype) else {
                return Err(invalid_scene(format!(
                    "instance {i} uses prototype {}, but the scene has {} prototypes",
                    instance.prototype,
                    prototypes.len()
                )));
            };
            let m = instance.world_from_object;
            normal_from_object.push(normal_matrix(i, &m)?);
            if let Some(g) = flat.get_mut(i).and_then(Option::take) {
                // SAFETY: live handles; the top scene keeps its own reference to `g`.
                unsafe {
                    sys::rtcCommitGeometry(g.0);
                    sys::rtcAttachGeometryByID(top.0, g.0, i as u32);
                }
                device.check(&format!("adding instance {i}"))?;
                attached += 1;
                continue;
            }
            let Some(child) = child else { continue }; // an empty prototype: nothing to hit
            let what = format!("adding instance {i}");
            let g = device.new_geometry(sys::RTC_GEOMETRY_TYPE_INSTANCE, &what)?;
            let xfm: [f32; 12] = [
                m.x_axis.x, m.x_axis.y, m.x_axis.z, m.y_axis.x, m.y_axis.y, m.y_axis.z, m.z_axis.x, m.z_axis.y,
                m.z_axis.z, m.w_axis.x, m.w_axis.y, m.w_axis.z,
            ];
            // SAFETY: live handles; `xfm` holds the 12 floats FLOAT3X4_COLUMN_MAJOR reads.
            unsafe {
                sys::rtcSetGeometryInstancedScene(g.0, child.0);
                sys::rtcSetGeometryTransform(g.0, 0, sys::RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, xfm.as_ptr().cast());
                sys::rtcCommitGeometry(g.0);
                sys::rtcAttachGeometryByID(top.0, g.0, i as u32);
            }
            device.check(&what)?;
            attached += 1;
        }
        // SAFETY: live scene, built on this thread only.
        unsafe { sys::rtcCommitScene(top.0) };
        device.check("building the top-level BVH")?;

        let bounds = if attached == 0 {
            Aabb::EMPTY
        } else {
            let mut b = sys::RTCBounds::default();
            // SAFETY: committed scene; `b` is a writable RTCBounds.
            unsafe { sys::rtcGetSceneBounds(top.0, &mut b) };
            device.check("reading the scene bounds")?;
            Aabb::new(Vec3::new(b.lower_x, b.lower_y, b.lower_z), Vec3::new(b.upper_x, b.upper_y, b.upper_z))
        };

        Ok(EmbreeScene {
            top,
            _prototypes: prototypes,
            normal_from_object,
            smooth,
            bounds,
            _user_data: user_data,
            device,
        })
    }
}

impl Accelerator for EmbreeAccelerator {
    fn name(&self) -> &str {
        "embree"
    }

    fn build(&self, geometry: &SceneGeometry) -> Result<Box<dyn TraceableScene>> {
        Ok(Box::new(self.build_scene(geometry)?))
    }

    fn prepare_thread(&self) {
        enable_flush_denormals();
    }
}

/// The inverse transpose of the 3×3 part, which carries object-space normals to world space.
fn normal_matrix(i: usize, m: &Mat4) -> Result<Mat3> {
    if !m.is_finite() {
        return Err(invalid_scene(format!("instance {i} has a transform with non-finite entries")));
    }
    let row3 = m.row(3);
    if (row3 - Vec4::W).abs().max_element() > 1e-6 {
        return Err(invalid_scene(format!("instance {i} has a projective transform; only affine ones can be traced")));
    }
    let m3 = Mat3::from_mat4(*m);
    let det = m3.determinant();
    if det == 0.0 || !det.is_finite() {
        return Err(invalid_scene(format!("instance {i} has a singular transform (it flattens its object)")));
    }
    Ok(m3.inverse().transpose())
}

fn check_count(index: usize, kind: &str, what: &str, n: usize) -> Result<u32> {
    u32::try_from(n).ok().filter(|&n| n < sys::RTC_INVALID_GEOMETRY_ID).ok_or_else(|| {
        invalid_scene(format!("prototype {index} ({kind}) has {n} {what}, more than Embree can address"))
    })
}

/// Builds and commits one prototype's scene, or `None` when it has nothing to hit.
fn build_prototype(
    device: &Device,
    index: usize,
    prototype: &Geometry,
    user_data: &mut UserData,
) -> Result<Option<SceneHandle>> {
    let what = |kind: &str| format!("building prototype {index} ({kind})");
    let geometry = match prototype {
        Geometry::Triangles(mesh) => triangles(device, index, mesh, None)?,
        Geometry::Spheres(spheres) => sphere_points(device, index, spheres, None)?,
        Geometry::Curves(curves) => round_linear_curves(device, index, curves, None)?,
        Geometry::Custom(custom) => user_geometry(device, index, custom, user_data)?,
    };
    let Some((geometry, kind)) = geometry else { return Ok(None) };
    let what = what(kind);
    let scene = device.new_scene(&what)?;
    // SAFETY: live handles; the scene keeps its own reference to the geometry.
    unsafe {
        sys::rtcCommitGeometry(geometry.0);
        sys::rtcAttachGeometryByID(scene.0, geometry.0, 0);
    }
    drop(geometry);
    device.check(&what)?;
    // SAFETY: live scene, built on this thread only.
    unsafe { sys::rtcCommitScene(scene.0) };
    device.check(&what)?;
    if let Some(user) = user_data.last() {
        if matches!(prototype, Geometry::Custom(_)) && user.bad_bounds.load(Ordering::Relaxed) {
            return Err(backend_error(format!(
                "{what}: the custom geometry's bounds panicked or were not finite for some part"
            )));
        }
    }
    Ok(Some(scene))
}

/// The uniform scale of `m`'s linear part, or `None` when it is not a similarity
/// (rotation, reflection, translation and one scale), which is what spheres and round
/// curves stay under.
fn similarity_scale(m: &Mat4) -> Option<f32> {
    let (x, y, z) = (m.x_axis.truncate(), m.y_axis.truncate(), m.z_axis.truncate());
    let s = x.length();
    let tol = 1e-5 * s;
    let orthogonal = x.dot(y).abs() <= tol * s && x.dot(z).abs() <= tol * s && y.dot(z).abs() <= tol * s;
    let uniform = (y.length() - s).abs() <= tol && (z.length() - s).abs() <= tol;
    let affine = m.row(3) == Vec4::new(0.0, 0.0, 0.0, 1.0);
    (s > 0.0 && s.is_finite() && orthogonal && uniform && affine).then_some(s)
}

/// `prototype` as an uncommitted geometry in world space under `m`, or `None` when it
/// must stay an instance (custom geometry, a transform the primitive cannot take) or has
/// nothing to hit.
fn world_geometry(device: &Device, index: usize, prototype: &Geometry, m: &Mat4) -> Result<Option<GeometryHandle>> {
    if !m.is_finite() {
        return Ok(None); // the instance check reports it
    }
    let g = match prototype {
        Geometry::Triangles(mesh) => {
            if m.row(3) != Vec4::new(0.0, 0.0, 0.0, 1.0) {
                return Ok(None);
            }
            triangles(device, index, mesh, Some((m, 1.0)))?
        }
        Geometry::Spheres(set) => {
            let Some(s) = similarity_scale(m) else { return Ok(None) };
            sphere_points(device, index, set, Some((m, s)))?
        }
        Geometry::Curves(curves) => {
            let Some(s) = similarity_scale(m) else { return Ok(None) };
            round_linear_curves(device, index, curves, Some((m, s)))?
        }
        Geometry::Custom(_) => return Ok(None),
    };
    Ok(g.map(|(g, _)| g))
}

/// A transform that flattening bakes into a primitive's points: the matrix and its uniform
/// scale (for radii). `None` keeps object space.
type Bake<'a> = Option<(&'a Mat4, f32)>;

#[inline]
fn bake_point(bake: Bake<'_>, p: Vec3, r: f32) -> [f32; 4] {
    match bake {
        Some((m, s)) => {
            let q = m.transform_point3(p);
            [q.x, q.y, q.z, r * s]
        }
        None => [p.x, p.y, p.z, r],
    }
}

fn triangles(
    device: &Device,
    index: usize,
    mesh: &TriangleMesh,
    bake: Bake<'_>,
) -> Result<Option<(GeometryHandle, &'static str)>> {
    const KIND: &str = "triangle mesh";
    mesh.validate().map_err(|e| invalid_scene(format!("prototype {index} ({KIND}): {e}")))?;
    check_count(index, KIND, "vertices", mesh.positions.len())?;
    check_count(index, KIND, "triangles", mesh.triangles.len())?;
    if mesh.triangles.is_empty() {
        return Ok(None);
    }
    let what = format!("building prototype {index} ({KIND})");
    let g = device.new_geometry(sys::RTC_GEOMETRY_TYPE_TRIANGLE, &what)?;
    let positions = mesh.positions.iter().map(|&p| {
        let [x, y, z, _] = bake_point(bake, p, 0.0);
        [x, y, z]
    });
    device.new_buffer(&g, sys::RTC_BUFFER_TYPE_VERTEX, sys::RTC_FORMAT_FLOAT3, positions, &what)?;
    device.new_buffer(&g, sys::RTC_BUFFER_TYPE_INDEX, sys::RTC_FORMAT_UINT3, mesh.triangles.iter().copied(), &what)?;
    Ok(Some((g, KIND)))
}

fn sphere_points(
    device: &Device,
    index: usize,
    set: &SphereSet,
    bake: Bake<'_>,
) -> Result<Option<(GeometryHandle, &'static str)>> {
    const KIND: &str = "spheres";
    if let Some((i, (c, r))) =
        set.spheres.iter().enumerate().find(|(_, (c, r))| !c.is_finite() || !r.is_finite() || *r < 0.0)
    {
        return Err(invalid_scene(format!("prototype {index} ({KIND}): sphere {i} has centre {c} and radius {r}")));
    }
    check_count(index, KIND, "spheres", set.spheres.len())?;
    if set.spheres.is_empty() {
        return Ok(None);
    }
    let what = format!("building prototype {index} ({KIND})");
    let g = device.new_geometry(sys::RTC_GEOMETRY_TYPE_SPHERE_POINT, &what)?;
    let points = set.spheres.iter().map(|&(c, r)| bake_point(bake, c, r));
    device.new_buffer(&g, sys::RTC_BUFFER_TYPE_VERTEX, sys::RTC_FORMAT_FLOAT4, points, &what)?;
    Ok(Some((g, KIND)))
}

fn round_linear_curves(
    device: &Device,
    index: usize,
    curves: &CurveSet,
    bake: Bake<'_>,
) -> Result<Option<(GeometryHandle, &'static str)>> {
    const KIND: &str = "curves";
    let n = curves.points.len();
    check_count(index, KIND, "points", n)?;
    let mut previous = 0u32;
    for (s, &start) in curves.strand_starts.iter().enumerate() {
        if start < previous || start as usize > n {
            return Err(invalid_scene(format!(
                "prototype {index} ({KIND}): strand {s} starts at point {start}, after {previous} and of {n} points"
            )));
        }
        previous = start;
    }
    if let Some((i, (p, r))) =
        curves.points.iter().enumerate().find(|(_, (p, r))| !p.is_finite() || !r.is_finite() || *r < 0.0)
    {
        return Err(invalid_scene(format!("prototype {index} ({KIND}): point {i} is {p} with radius {r}")));
    }

    // One index per segment (its first point); the flags say which neighbours exist, so
    // joints inside a strand are seamless and strand ends get round caps.
    let segments = curves.segment_count();
    let mut starts = Vec::with_capacity(segments);
    let mut flags = Vec::with_capacity(segments);
    for s in 0..curves.strand_count() {
        let first = curves.strand_starts[s] as usize;
        let count = curves.strand(s).len().saturating_sub(1);
        for k in 0..count {
            starts.push((first + k) as u32);
            let mut f = 0u8;
            if k > 0 {
                f |= sys::RTC_CURVE_FLAG_NEIGHBOR_LEFT;
            }
            if k + 1 < count {
                f |= sys::RTC_CURVE_FLAG_NEIGHBOR_RIGHT;
            }
            flags.push(f);
        }
    }
    check_count(index, KIND, "segments", starts.len())?;
    if starts.is_empty() {
        return Ok(None);
    }
    let what = format!("building prototype {index} ({KIND})");
    let g = device.new_geometry(sys::RTC_GEOMETRY_TYPE_ROUND_LINEAR_CURVE, &what)?;
    let points = curves.points.iter().map(|&(p, r)| bake_point(bake, p, r));
    device.new_buffer(&g, sys::RTC_BUFFER_TYPE_VERTEX, sys::RTC_FORMAT_FLOAT4, points, &what)?;
    device.new_buffer(&g, sys::RTC_BUFFER_TYPE_INDEX, sys::RTC_FORMAT_UINT, starts.into_iter(), &what)?;
    device.new_buffer(&g, sys::RTC_BUFFER_TYPE_FLAGS, sys::RTC_FORMAT_UCHAR, flags.into_iter(), &what)?;
    // SAFETY: `g` is a live geometry; the filter never unwinds and only reads the packet
    // Embree hands it.
    unsafe {
        sys::rtcSetGeometryIntersectFilterFunction(g.0, Some(cull_curve_backfaces));
        sys::rtcSetGeometryOccludedFilterFunction(g.0, Some(cull_curve_backfaces));
    }
    device.check(&what)?;
    Ok(Some((g, KIND)))
}

/// Curves are one-sided, as Mitsuba's are: a hit whose geometric normal faces along the
/// ray is the inside of a fibre, seen by a ray that starts within it (light leaving the
/// fibre it just entered, in a path tracer), and is ignored. Rays from outside reach a
/// fibre's front first, so nothing else changes.
///
/// # Safety
/// Embree passes a valid argument block for `N` rays.
unsafe extern "C" fn cull_curve_backfaces(args: *const sys::RTCFilterFunctionNArguments) {
    // SAFETY: Embree's argument block and packets are valid for the call; indices stay
    // below `N`. Nothing here can panic.
    unsafe {
        let a = &*args;
        for i in 0..a.N {
            let valid = a.valid.add(i as usize);
            if *valid == 0 {
                continue;
            }
            let d = (
                *sys::RTCRayN_dir_x(a.ray, a.N, i),
                *sys::RTCRayN_dir_y(a.ray, a.N, i),
                *sys::RTCRayN_dir_z(a.ray, a.N, i),
            );
            let n = (
                *sys::RTCHitN_Ng_x(a.hit, a.N, i),
                *sys::RTCHitN_Ng_y(a.hit, a.N, i),
                *sys::RTCHitN_Ng_z(a.hit, a.N, i),
            );
            if d.0 * n.0 + d.1 * n.1 + d.2 * n.2 > 0.0 {
                *valid = 0;
            }
        }
    }
}

fn user_geometry(
    device: &Device,
    index: usize,
    custom: &Arc<dyn CustomGeometry>,
    user_data: &mut UserData,
) -> Result<Option<(GeometryHandle, &'static str)>> {
    const KIND: &str = "custom geometry";
    let parts = check_count(index, KIND, "parts", custom.part_count())?;
    if parts == 0 {
        return Ok(None);
    }
    let what = format!("building prototype {index} ({KIND})");
    let g = device.new_geometry(sys::RTC_GEOMETRY_TYPE_USER, &what)?;
    let user = Box::new(UserGeometry {
        geometry: custom.clone(),
        bad_bounds: AtomicBool::new(false),
        inst_prim_id: device.has_instance_arrays(),
    });
    let ptr = &*user as *const UserGeometry as *mut c_void;
    user_data.push(user);
    // SAFETY: live geometry; `ptr` stays valid until the scene that owns it is dropped
    // (EmbreeScene drops its Embree scenes before its user data).
    unsafe {
        sys::rtcSetGeometryUserPrimitiveCount(g.0, parts);
        sys::rtcSetGeometryUserData(g.0, ptr);
        sys::rtcSetGeometryBoundsFunction(g.0, Some(user_bounds), ptr);
        sys::rtcSetGeometryIntersectFunction(g.0, Some(user_intersect));
        sys::rtcSetGeometryOccludedFunction(g.0, Some(user_occluded));
    }
    device.check(&what)?;
    Ok(Some((g, KIND)))
}

// ---- the built scene -------------------------------------------------------------------------

/// The valid mask of a 16-ray packet. Embree reads it with one aligned 64-byte load, so it
/// must be 64-byte aligned like the packet: a plain `[i32; 16]` on the stack is only
/// 4-byte aligned and crashed `rtcIntersect16` (SIGSEGV) as soon as a change elsewhere
/// moved it off a 64-byte boundary.
#[repr(C, align(64))]
struct Valid16([i32; 16]);

/// A committed Embree scene: shared by all tracing threads, released on drop.
pub struct EmbreeScene {
    // Field order is drop order: the top-level scene, then the prototypes it instances,
    // then the user data their callbacks read, then the device.
    top: SceneHandle,
    _prototypes: Vec<Option<SceneHandle>>,
    normal_from_object: Vec<Mat3>,
    /// Per instance, its mesh when that is smooth (read for shading normals).
    smooth: Vec<Option<Arc<TriangleMesh>>>,
    bounds: Aabb,
    _user_data: UserData,
    device: Arc<Device>,
}

impl fmt::Debug for EmbreeScene {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("EmbreeScene")
            .field("instances", &self.normal_from_object.len())
            .field("bounds", &self.bounds)
            .finish_non_exhaustive()
    }
}

/// The part of `[t_min, t_max]` Embree accepts, or `None` for rays that cannot hit.
#[inline(always)]
fn segment(ray: &Ray, t_min: f32, t_max: f32) -> Option<(f32, f32)> {
    let tnear = t_min.max(0.0);
    let ok = tnear <= t_max && ray.origin.is_finite() && ray.direction.is_finite() && ray.direction != Vec3::ZERO;
    ok.then_some((tnear, t_max))
}

#[inline(always)]
fn rtc_ray(ray: &Ray, tnear: f32, tfar: f32) -> sys::RTCRay {
    sys::RTCRay {
        org_x: ray.origin.x,
        org_y: ray.origin.y,
        org_z: ray.origin.z,
        tnear,
        dir_x: ray.direction.x,
        dir_y: ray.direction.y,
        dir_z: ray.direction.z,
        time: 0.0,
        tfar,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

const NO_HIT: sys::RTCHit = sys::RTCHit {
    Ng_x: 0.0,
    Ng_y: 0.0,
    Ng_z: 0.0,
    u: 0.0,
    v: 0.0,
    primID: sys::RTC_INVALID_GEOMETRY_ID,
    geomID: sys::RTC_INVALID_GEOMETRY_ID,
    instID: [sys::RTC_INVALID_GEOMETRY_ID],
    instPrimID: [sys::RTC_INVALID_GEOMETRY_ID],
};

impl EmbreeScene {
    /// The committed top-level `RTCScene`, for code that calls [`sys`] directly. It stays
    /// valid while `self` lives.
    pub fn raw(&self) -> sys::RTCScene {
        self.top.0
    }

    /// The device the scene was built on.
    pub fn device(&self) -> &Arc<Device> {
        &self.device
    }

    #[inline(always)]
    fn hit(&self, t: f32, ids: (u32, u32, u32), ng: Vec3, uv: (f32, f32)) -> Option<Hit> {
        let (geom_id, inst_id, prim_id) = ids;
        if geom_id == sys::RTC_INVALID_GEOMETRY_ID {
            return None;
        }
        // A flattened prototype is attached under its instance's index, in world space.
        let (instance, normal) = if inst_id == sys::RTC_INVALID_GEOMETRY_ID {
            (geom_id, ng)
        } else {
            match self.normal_from_object.get(inst_id as usize) {
                Some(m) => (inst_id, *m * ng),
                None => (inst_id, ng),
            }
        };
        let shading_normal = match self.smooth.get(instance as usize) {
            Some(Some(mesh)) if (prim_id as usize) < mesh.triangles.len() => {
                let n = mesh.shading_normal(prim_id as usize, uv.0, uv.1);
                let n = self.normal_from_object.get(instance as usize).map_or(n, |m| *m * n);
                // The object-space normal was turned to its face's side; a mirroring
                // transform keeps that, but say so against the hit's own normal.
                if n.dot(normal) < 0.0 {
                    -n
                } else {
                    n
                }
            }
            _ => normal,
        };
        Some(Hit { t, instance, part: prim_id, normal, shading_normal })
    }
}

impl TraceableScene for EmbreeScene {
    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        let (tnear, tfar) = segment(ray, t_min, t_max)?;
        let mut rayhit = sys::RTCRayHit { ray: rtc_ray(ray, tnear, tfar), hit: NO_HIT };
        let mut context = sys::RTCRayQueryContext::default();
        let mut args = sys::RTCIntersectArguments { context: &mut context, ..Default::default() };
        // SAFETY: committed scene; the structs match the library's layout (see sys).
        unsafe { sys::rtcIntersect1(self.top.0, &mut rayhit, &mut args) };
        let h = &rayhit.hit;
        self.hit(rayhit.ray.tfar, (h.geomID, h.instID[0], h.primID), Vec3::new(h.Ng_x, h.Ng_y, h.Ng_z), (h.u, h.v))
    }

    fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        let Some((tnear, tfar)) = segment(ray, t_min, t_max) else { return false };
        let mut r = rtc_ray(ray, tnear, tfar);
        let mut context = sys::RTCRayQueryContext::default();
        let mut args = sys::RTCOccludedArguments { context: &mut context, ..Default::default() };
        // SAFETY: committed scene; the structs match the library's layout (see sys).
        unsafe { sys::rtcOccluded1(self.top.0, &mut r, &mut args) };
        r.tfar == f32::NEG_INFINITY
    }

    /// Traces packets of 16 with `rtcIntersect16`.
    fn intersect_many(&self, rays: &[Ray], t_min: f32, t_max: f32, hits: &mut [Option<Hit>]) {
        debug_assert_eq!(rays.len(), hits.len());
        let mut packet = sys::RTCRayHit16::default();
        for (rays, hits) in rays.chunks(16).zip(hits.chunks_mut(16)) {
            let mut valid = Valid16([0; 16]);
            let valid = &mut valid.0;
            for (i, ray) in rays.iter().enumerate() {
                let Some((tnear, tfar)) = segment(ray, t_min, t_max) else { continue };
                valid[i] = -1;
                let r = &mut packet.ray;
                (r.org_x[i], r.org_y[i], r.org_z[i]) = (ray.origin.x, ray.origin.y, ray.origin.z);
                (r.dir_x[i], r.dir_y[i], r.dir_z[i]) = (ray.direction.x, ray.direction.y, ray.direction.z);
                (r.tnear[i], r.tfar[i], r.time[i]) = (tnear, tfar, 0.0);
                (r.mask[i], r.id[i], r.flags[i]) = (u32::MAX, i as u32, 0);
                packet.hit.geomID[i] = sys::RTC_INVALID_GEOMETRY_ID;
                packet.hit.instID[0][i] = sys::RTC_INVALID_GEOMETRY_ID;
            }
            if valid.iter().any(|&v| v != 0) {
                let mut context = sys::RTCRayQueryContext::default();
                let mut args = sys::RTCIntersectArguments {
                    context: &mut context,
                    flags: sys::RTC_RAY_QUERY_FLAG_COHERENT,
                    ..Default::default()
                };
                // SAFETY: committed scene; `valid` has 16 entries; layouts match (see sys).
                unsafe { sys::rtcIntersect16(valid.as_ptr(), self.top.0, &mut packet, &mut args) };
            }
            for (i, out) in hits.iter_mut().enumerate() {
                let h = &packet.hit;
                *out = if valid[i] == 0 {
                    None
                } else {
                    let ng = Vec3::new(h.Ng_x[i], h.Ng_y[i], h.Ng_z[i]);
                    self.hit(packet.ray.tfar[i], (h.geomID[i], h.instID[0][i], h.primID[i]), ng, (h.u[i], h.v[i]))
                };
            }
        }
    }

    fn bounds(&self) -> Aabb {
        self.bounds
    }
}
