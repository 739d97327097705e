//! The headless context and its framebuffers, on a real EGL device.

mod common;

use std::time::Instant;

use grsh_engine::EngineError;
use grsh_gl::{Framebuffer, GlContext};

#[test]
fn context_reports_renderer_and_a_45_core_version() {
    let t = Instant::now();
    let ctx = common::context();
    let first = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let again = common::context();
    let second = t.elapsed().as_secs_f64();
    eprintln!(
        "GL_RENDERER = {} | GL_VERSION = {} | GL_VENDOR = {} | software: {} | created in {:.1} ms, then {:.1} ms",
        ctx.renderer(),
        ctx.version(),
        ctx.vendor(),
        ctx.is_software(),
        first * 1e3,
        second * 1e3
    );
    assert!(!ctx.renderer().is_empty());
    assert!(ctx.gl_version() >= (4, 5), "{}", ctx.version());
    assert!(ctx.version().contains("Core Profile") || !ctx.version().contains("Compatibility"), "{}", ctx.version());
    if ctx.is_software() {
        assert!(ctx.renderer().contains("llvmpipe"), "Mesa's software device should be llvmpipe: {}", ctx.renderer());
    }
    assert!(ctx.max_renderbuffer_size() >= 4096);
    // Creation must be quick: the preview makes one per render. The first in a process
    // loads the driver; later ones take milliseconds. Generous bounds for busy machines.
    assert!(first < 5.0, "first context took {first} s");
    assert!(second < 1.0, "second context took {second} s");
    drop(again);
}

#[test]
fn a_cleared_framebuffer_reads_back_exactly_with_infinite_depth() {
    let ctx = common::context();
    let fb = Framebuffer::new(&ctx, 7, 5).unwrap();
    fb.clear([0.2, 0.4, 0.6, 1.0]).unwrap();
    let px = fb.read_rgba8().unwrap();
    assert_eq!(px.len(), 35);
    assert!(px.iter().all(|p| *p == [51, 102, 153, 255]), "{:?}", &px[..3]);
    let img = fb.read_image(&common::camera(50.0), 0.01).unwrap();
    assert_eq!((img.width, img.height), (7, 5));
    assert!(img.depth.iter().all(|d| *d == f32::INFINITY));
    assert!(img.colour.iter().all(|c| common::bytes_of(*c) == [51, 102, 153]));
}

#[test]
fn sizes_past_the_limits_are_clear_errors() {
    let ctx = common::context();
    let max = ctx.max_renderbuffer_size();
    let e = Framebuffer::new(&ctx, max + 1, 4).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, EngineError::Backend { backend: "opengl", .. }));
    assert!(text.contains("GL_MAX_RENDERBUFFER_SIZE") && text.contains(&format!("{}", max + 1)), "{text}");
    let e = Framebuffer::new(&ctx, 0, 4).unwrap_err();
    assert!(e.to_string().contains("empty"), "{e}");
}

#[test]
fn two_contexts_on_one_thread_each_keep_their_own_objects() {
    let a = common::context();
    let fa = Framebuffer::new(&a, 4, 4).unwrap();
    fa.clear([1.0, 0.0, 0.0, 1.0]).unwrap();
    let b = common::context();
    let fb = Framebuffer::new(&b, 4, 4).unwrap();
    fb.clear([0.0, 1.0, 0.0, 1.0]).unwrap();
    // Using `a`'s framebuffer again makes `a` current first.
    assert!(fa.read_rgba8().unwrap().iter().all(|p| *p == [255, 0, 0, 255]));
    assert!(fb.read_rgba8().unwrap().iter().all(|p| *p == [0, 255, 0, 255]));
    drop(fb);
    drop(b);
    assert!(fa.read_rgba8().unwrap().iter().all(|p| *p == [255, 0, 0, 255]));
}

#[test]
fn contexts_work_on_several_threads_at_once() {
    let handles: Vec<_> = (0..4)
        .map(|i| {
            std::thread::spawn(move || {
                let ctx = GlContext::headless().unwrap_or_else(|e| panic!("{e}"));
                let fb = Framebuffer::new(&ctx, 16, 8).unwrap();
                let v = i as f32 / 4.0;
                for _ in 0..5 {
                    fb.clear([v, 0.0, 0.0, 1.0]).unwrap();
                    let px = fb.read_rgba8().unwrap();
                    assert!(px.iter().all(|p| p[0] == common::byte(v)));
                }
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }
}

/// The context and a framebuffer print nothing (no driver chatter on stderr): checked in
/// a child process, so that the harness's own capture cannot hide it.
#[test]
fn creating_a_context_prints_nothing() {
    if std::env::var_os("GRSH_GL_QUIET_CHILD").is_some() {
        let ctx = common::context();
        let fb = Framebuffer::new(&ctx, 4, 4).unwrap();
        fb.clear([0.0; 4]).unwrap();
        fb.read_rgba8().unwrap();
        return;
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "creating_a_context_prints_nothing", "--test-threads=1", "--nocapture"])
        .env("GRSH_GL_QUIET_CHILD", "1")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "child failed: {stdout}\n{stderr}");
    assert!(stdout.contains("1 passed"), "{stdout}");
    assert_eq!(stderr.trim(), "", "context creation wrote to stderr");
}
