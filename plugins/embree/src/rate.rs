//! Ray rates on curves: the accelerator's against raw Embree's, for `grsh bench pbr`.

use std::time::Instant;

use grsh_engine::glam::Mat4;
use grsh_engine::{CurveSet, Geometry, InstanceDesc, Ray, Result, SceneGeometry, TraceableScene};

use crate::{sys, Device, EmbreeAccelerator};

/// Closest-hit rays per second on one thread, through [`EmbreeAccelerator`] (the scene a
/// renderer gets: its curve filter, hit conversion and all) and through a bare Embree scene
/// of the same curves (one round linear curve geometry, no filter, `rtcIntersect1`
/// straight from a loop), tracing the same `rays` `repeats` times each. Also returns how
/// many rays hit, for each, so a caller can see that both traced the same thing.
pub fn curve_ray_rates(curves: &CurveSet, rays: &[Ray], repeats: usize) -> Result<[(f64, usize); 2]> {
    let accelerator = EmbreeAccelerator::new();
    let geometry = SceneGeometry {
        prototypes: vec![Geometry::Curves(std::sync::Arc::new(curves.clone()))],
        instances: vec![InstanceDesc { prototype: 0, world_from_object: Mat4::IDENTITY }],
    };
    let scene = accelerator.build_scene(&geometry)?;
    crate::enable_flush_denormals();
    let repeats = repeats.max(1);

    let t = Instant::now();
    let mut ours = 0;
    for _ in 0..repeats {
        ours = rays.iter().filter(|r| scene.intersect(r, 0.0, f32::INFINITY).is_some()).count();
    }
    let ours_rate = (rays.len() * repeats) as f64 / t.elapsed().as_secs_f64();

    let device = Device::new()?;
    let raw = device.new_scene("raw rate scene")?;
    let (g, _) = crate::round_linear_curves(&device, 0, curves, None)?
        .ok_or_else(|| crate::invalid_scene("the curves have no segments".into()))?;
    // SAFETY: live handles built on this thread; the raw scene has no filter functions.
    unsafe {
        sys::rtcSetGeometryIntersectFilterFunction(g.0, None);
        sys::rtcSetGeometryOccludedFilterFunction(g.0, None);
        sys::rtcCommitGeometry(g.0);
        sys::rtcAttachGeometryByID(raw.0, g.0, 0);
        sys::rtcCommitScene(raw.0);
    }
    device.check("building the raw rate scene")?;
    let t = Instant::now();
    let mut theirs = 0;
    for _ in 0..repeats {
        theirs = 0;
        for r in rays {
            let mut rh = sys::RTCRayHit { ray: crate::rtc_ray(r, 0.0, f32::INFINITY), hit: crate::NO_HIT };
            let mut context = sys::RTCRayQueryContext::default();
            let mut args = sys::RTCIntersectArguments { context: &mut context, ..Default::default() };
            // SAFETY: committed scene; layouts match (see sys).
            unsafe { sys::rtcIntersect1(raw.0, &mut rh, &mut args) };
            theirs += usize::from(rh.hit.geomID != sys::RTC_INVALID_GEOMETRY_ID);
        }
    }
    let raw_rate = (rays.len() * repeats) as f64 / t.elapsed().as_secs_f64();
    Ok([(ours_rate, ours), (raw_rate, theirs)])
}
