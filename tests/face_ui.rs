//! examples/face.lua in a real window under a private Xvfb, driven with xdotool the way a
//! person would: a drag turns the head, another style changes the hair, Hair Lighting
//! changes the image, Save image writes a PNG equal to the window's scene area, a style
//! whose function fails leaves its error in the status line and the old hair on screen,
//! Colour changes the hair's hue, Length regrows it, and Quit exits with status 0.
//!
//! Set GRSH_TEST_SHOTS=DIR to keep the screenshots it compares.

mod common;

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use common::x11::{differing, wait_for, App, Shot, Xvfb};
use common::*;

const TITLE: &str = "grsh face demo";

struct Scene {
    x: i32,
    y: i32,
    w: i32,
    h: i32,
}

impl Scene {
    fn crop(&self, app: &App, shot: &Shot) -> Vec<u8> {
        shot.crop(app.origin.0 + self.x, app.origin.1 + self.y, self.w, self.h)
    }
}

/// Waits until the scene area stops changing (two screenshots 200 ms apart agree).
fn settled(x: &Xvfb, app: &App, scene: &Scene) -> Vec<u8> {
    let mut last = scene.crop(app, &x.screenshot());
    wait_for("the scene to settle", 30, || {
        std::thread::sleep(Duration::from_millis(200));
        let now = scene.crop(app, &x.screenshot());
        let same = differing(&now, &last, 0) == 0;
        last = now;
        same.then(|| last.clone())
    })
}

fn keep(name: &str, scene: &Scene, rgb: &[u8]) {
    if let Some(dir) = std::env::var_os("GRSH_TEST_SHOTS") {
        let dir = PathBuf::from(dir);
        let _ = std::fs::create_dir_all(&dir);
        Png::write(&dir.join(format!("{name}.png")), scene.w as u32, scene.h as u32, rgb);
    }
}

/// The scene's pixels with a window-relative rectangle painted black.
fn blank(rgb: &[u8], scene: &Scene, r: (i32, i32, i32, i32)) -> Vec<u8> {
    let mut out = rgb.to_vec();
    for y in (r.1 - scene.y).max(0)..(r.1 + r.3 - scene.y).min(scene.h) {
        for x in (r.0 - scene.x).max(0)..(r.0 + r.2 - scene.x).min(scene.w) {
            let i = ((y * scene.w + x) * 3) as usize;
            out[i..i + 3].fill(0);
        }
    }
    out
}

/// Mean hue (degrees) of the pixels where two views of the scene differ: the hair.
fn hue_of_changed(a: &[u8], b: &[u8]) -> (f64, f64, usize) {
    let (mut sa, mut sb, mut n) = ([0f64; 3], [0f64; 3], 0usize);
    for (p, q) in a.chunks(3).zip(b.chunks(3)) {
        if p.iter().zip(q).any(|(x, y)| x.abs_diff(*y) > 30) {
            for k in 0..3 {
                sa[k] += p[k] as f64;
                sb[k] += q[k] as f64;
            }
            n += 1;
        }
    }
    let hue = |c: [f64; 3]| {
        let (r, g, b) = (c[0], c[1], c[2]);
        let h = (3f64.sqrt() * (g - b)).atan2(2.0 * r - g - b).to_degrees();
        if h < 0.0 {
            h + 360.0
        } else {
            h
        }
    };
    (hue(sa), hue(sb), n)
}

#[test]
fn the_face_demo_turns_restyles_lights_saves_recolours_and_quits() {
    let x = Xvfb::start();
    let s = Scratch::new("face-ui");
    let styles = s.path().join("broken.lua");
    std::fs::write(
        &styles,
        "local styles, names = ...\n\
         styles.broken = {\n\
           length = function() error('this style is broken on purpose') end,\n\
           force = function() return {0, -1, 0} end,\n\
           clip = function() return {} end,\n\
         }\n\
         table.insert(names, 'broken')\n",
    )
    .unwrap();
    let face = project().join("examples/face.lua");
    let mut command = Command::new(env!("CARGO_BIN_EXE_grsh"));
    command.args([face.to_str().unwrap(), "--fps", "--styles", styles.to_str().unwrap()]).current_dir(s.path());
    let mut app = App::launch(&x, command, TITLE);

    // The first style grows and its preview shows.
    wait_for("the first hair", 60, || app.status().filter(|t| t.contains("drag to turn")).map(drop));
    let area = wait_for("the scene image", 30, || app.rect("image", "scene"));
    let scene = Scene { x: area.0, y: area.1, w: area.2, h: area.3 };
    let start = settled(&x, &app, &scene);
    keep("0-start", &scene, &start);

    // A drag with button one over the centre turns the head.
    let (cx, cy) = (scene.x + scene.w / 2, scene.y + scene.h / 2);
    x.xdotool(&["mousemove", "--window", &app.id, &cx.to_string(), &cy.to_string(), "mousedown", "1"]);
    for step in 1..=12 {
        std::thread::sleep(Duration::from_millis(60));
        let px = (cx + step * 14).to_string();
        let py = (cy + step * 3).to_string();
        x.xdotool(&["mousemove", "--window", &app.id, &px, &py]);
    }
    std::thread::sleep(Duration::from_millis(300));
    x.xdotool(&["mouseup", "1"]);
    let turned = settled(&x, &app, &scene);
    keep("1-turned", &scene, &turned);
    let changed = differing(&start, &turned, 24);
    assert!(changed > 3000, "the drag changed only {changed} pixels of the scene");
    let fps: Vec<String> = app.lines.lock().unwrap().iter().filter(|l| l.starts_with("drag:")).cloned().collect();
    assert!(!fps.is_empty(), "--fps printed no frame rate during the drag; stderr:\n{}", app.log());
    eprintln!("{}", fps.join("\n"));

    // Another style changes the hair.
    app.menu(&x, "Style", "crop");
    wait_for("the crop to grow", 60, || app.status().filter(|t| t.starts_with("crop:")).map(drop));
    let cropped = settled(&x, &app, &scene);
    keep("2-crop", &scene, &cropped);
    let changed = differing(&turned, &cropped, 24);
    assert!(changed > 3000, "choosing the crop changed only {changed} pixels");

    // Hair Lighting renders the hair lit and shadowed: the image changes.
    app.click(&x, "button", "Hair Lighting");
    wait_for("the hair lighting", 60, || app.status().filter(|t| t.starts_with("hair lighting done")).map(drop));
    let lit = settled(&x, &app, &scene);
    keep("3-lit", &scene, &lit);
    let changed = differing(&cropped, &lit, 24);
    assert!(changed > 3000, "Hair Lighting changed only {changed} pixels");

    // Save image writes exactly what the window shows.
    let shown = settled(&x, &app, &scene);
    app.menu(&x, "File", "Save image…");
    app.click(&x, "button", "Save");
    let saved = s.path().join("face.png");
    wait_for("face.png", 20, || app.status().filter(|t| t.starts_with("saved")).map(drop));
    let png = Png::read(&saved);
    assert_eq!((png.width as i32, png.height as i32), (scene.w, scene.h), "the PNG is not the scene area's size");
    let off = differing(&png.rgb, &shown, 2);
    assert_eq!(off, 0, "{off} pixels of the saved PNG differ from the window's scene area");

    // A style whose length function raises: the error in the status line, the old hair kept.
    let before = settled(&x, &app, &scene);
    app.menu(&x, "Style", "broken");
    let status = wait_for("the style's error", 30, || app.status().filter(|t| t.contains("failed")));
    assert!(status.contains("broken on purpose"), "the status line says {status:?}");
    std::thread::sleep(Duration::from_millis(500));
    let after = settled(&x, &app, &scene);
    keep("5-before-broken", &scene, &before);
    keep("6-after-broken", &scene, &after);
    assert_eq!(differing(&before, &after, 0), 0, "a failing style changed the picture");

    // Colour: pick a hue in the colour dialog; the hair's hue follows.
    app.menu(&x, "Parameters", "Colour…");
    wait_for("the colour picker", 20, || app.rect("picker", "Hair colour"));
    // A new egui window lays itself out in an invisible first pass, then moves: wait, re-read.
    std::thread::sleep(Duration::from_millis(400));
    let picker = app.rect("hue", "Hair colour").unwrap();
    let dialog = app.rect("dialog", "Hair colour").unwrap();
    let opened = settled(&x, &app, &scene);
    // Press the hue bar at 2/3 of its width (blue).
    let (hx, hy) = (picker.0 + picker.2 * 2 / 3, picker.1 + picker.3 / 2);
    x.xdotool(&[
        "mousemove",
        "--window",
        &app.id,
        &hx.to_string(),
        &hy.to_string(),
        "mousedown",
        "1",
        "sleep",
        "0.15",
        "mouseup",
        "1",
    ]);
    wait_for("a new picture", 20, || (differing(&opened, &scene.crop(&app, &x.screenshot()), 24) > 2000).then_some(()));
    let recoloured = settled(&x, &app, &scene);
    keep("4-recoloured", &scene, &recoloured);
    // Compare outside the dialog only: its own swatch changes colour too.
    let (blank_a, blank_b) = (blank(&opened, &scene, dialog), blank(&recoloured, &scene, dialog));
    let (h0, h1, n) = hue_of_changed(&blank_a, &blank_b);
    let dh = (h1 - h0).abs().min(360.0 - (h1 - h0).abs());
    assert!(n > 2000 && dh > 40.0, "the hair's hue went from {h0:.0}° to {h1:.0}° over {n} pixels");

    // Length: the slider's left end regrows the hair at 0.3 of its length.
    app.menu(&x, "Parameters", "Length…");
    wait_for("the length slider", 20, || app.rect("slider", "length"));
    std::thread::sleep(Duration::from_millis(400));
    let slider = app.rect("slider", "length").unwrap();
    let lengths = app.rect("dialog", "Hair length").unwrap();
    let (sx, sy) = ((slider.0 + 2).to_string(), (slider.1 + slider.3 / 2).to_string());
    x.xdotool(&["mousemove", "--window", &app.id, &sx, &sy, "mousedown", "1", "sleep", "0.15", "mouseup", "1"]);
    wait_for("the shorter hair", 60, || app.status().filter(|t| t.contains("0.30× length:")).map(drop));
    let shorter = settled(&x, &app, &scene);
    keep("7-shorter", &scene, &shorter);
    let cover = |rgb: &[u8]| blank(&blank(rgb, &scene, dialog), &scene, lengths);
    let changed = differing(&cover(&recoloured), &cover(&shorter), 24);
    assert!(changed > 1000, "regrowing at 0.3× length changed only {changed} pixels");

    app.menu(&x, "File", "Quit");
    let status = app.wait_exit(20);
    assert!(status.success(), "face.lua exited with {status}; stderr:\n{}", app.log());
}
