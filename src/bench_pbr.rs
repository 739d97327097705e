//! `grsh bench pbr`: the physically based renderer against Mitsuba 3 on the reference
//! scenes (`../shared/reference/hair-pbr`): grsh's time and error, and, when Mitsuba is
//! installed (`--mitsuba`), Mitsuba's time on the same scene, camera, light and spp, run
//! in the same command.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::pipeline::{render_frame, FrameRequest};
use grsh_engine::{FramePlan, Image, ParamValue, Registry};

use crate::reference;

/// Renders one reference scene with grsh's path tracer at `spp`, returning the image and
/// the seconds from loading the scene to the EXR written.
pub fn render_reference(
    registry: &Registry,
    dir: &Path,
    spp: u32,
    seed: u64,
    out: &Path,
) -> Result<(Image, f64, reference::ReferenceScene), String> {
    let t = Instant::now();
    let sc = reference::load(dir)?;
    let settings = sc
        .settings
        .clone()
        .with("samples", ParamValue::Number(f64::from(spp)))
        .with("seed", ParamValue::Number(seed as f64));
    let plan = FramePlan::resolve(registry, &settings).map_err(|e| e.to_string())?;
    let req = FrameRequest {
        scene: &sc.scene,
        camera: sc.camera,
        width: sc.width,
        height: sc.height,
        ambient: sc.ambient,
        lights: &sc.lights,
        window: None,
    };
    let frame = render_frame(&plan, &req, &grsh_engine::progress::NoProgress).map_err(|e| e.to_string())?;
    frame.image.write(out, &Default::default()).map_err(|e| e.to_string())?;
    Ok((frame.image, t.elapsed().as_secs_f64(), sc))
}

pub fn run(registry: Arc<Registry>, dir: Option<PathBuf>, spp: u32, runs: usize) -> Result<(), String> {
    let dir = dir.or_else(reference::default_dir).ok_or(
        "the reference scenes are not here: pass --reference DIR (the hair-pbr folder of the project's shared material)",
    )?;
    let tmp = std::env::temp_dir().join(format!("grsh-bench-pbr-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(|e| format!("cannot make {}: {e}", tmp.display()))?;
    println!("pbr: grsh's path tracer on the Mitsuba 3 reference scenes in {}", dir.display());
    println!("{:<8} {:>5} {:>10} {:>10} {:>12} {:>12}", "scene", "spp", "best s", "median s", "rel_mae", "rel_bias");
    for name in ["ball", "swatch"] {
        let sdir = dir.join(name);
        let reference = Image::read(&sdir.join("reference.exr")).map_err(|e| e.to_string())?;
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..runs.max(1) {
            let (img, secs, _) = render_reference(&registry, &sdir, spp, 1, &tmp.join(format!("{name}.exr")))?;
            times.push(secs);
            last = Some(img);
        }
        times.sort_by(f64::total_cmp);
        if let (Ok(keep), Some(img)) = (std::env::var("GRSH_BENCH_KEEP"), last.as_ref()) {
            // Side-by-side pictures for people: grsh left, Mitsuba right, sRGB.
            let srgb = grsh_engine::image::WriteOptions { transfer: grsh_engine::Transfer::Srgb, ..Default::default() };
            let mut pair = Image::try_new(img.width * 2, img.height).map_err(|e| e.to_string())?;
            for y in 0..img.height {
                for x in 0..img.width {
                    let i = pair.index(x, y);
                    pair.colour[i] = img.colour[img.index(x, y)];
                    let j = pair.index(x + img.width, y);
                    pair.colour[j] = reference.colour[reference.index(x, y)];
                }
            }
            pair.write(&Path::new(&keep).join(format!("{name}-pair.png")), &srgb).map_err(|e| e.to_string())?;
            img.write(&Path::new(&keep).join(format!("{name}.exr")), &Default::default()).map_err(|e| e.to_string())?;
        }
        let m = reference::compare(last.as_ref().unwrap_or(&reference), &reference)?;
        println!(
            "{name:<8} {spp:>5} {:>10.3} {:>10.3} {:>12.4} {:>12.5}",
            times[0],
            times[times.len() / 2],
            m.rel_mae[3],
            m.rel_bias[3]
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}
