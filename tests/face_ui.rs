//! examples/face.lua in a real window under a private Xvfb, driven with xdotool the way a
//! person would: a drag turns the head, another style changes the hair, Hair Lighting
//! changes the image, Save image writes a PNG equal to the window's scene area, a style
//! whose function fails leaves its error in the status line and the old hair on screen,
//! Colour changes the hair's hue, Length regrows it, and Quit exits with status 0.
//!
//! The window keeps the mode the user chose: after Hair Lighting, a drag over the colour
//! picker shows previews while it lasts and then one Hair Lighting picture of the new colour
//! (no render started per step and none cancelled), regrowing at another length lights the
//! hair again, and a drag over the head turns it in the preview and ends lit again; each time
//! the status line ends saying the render is done and what it shows. Which mode made each
//! picture on screen comes from the window's `event done <job> <preset>` lines.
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

/// The log's length now: events after it are the program's answer to what the test does next.
fn mark(app: &App) -> usize {
    app.lines.lock().unwrap().len()
}

/// The presets of the pictures put on screen after log line `from`, in order
/// (`preview`, `hair-lighting`, `hybrid`).
fn shown_since(app: &App, from: usize) -> Vec<String> {
    let lines = app.lines.lock().unwrap();
    lines[from.min(lines.len())..]
        .iter()
        .filter_map(|l| l.strip_prefix("event done ")?.split(' ').nth(1).map(str::to_string))
        .collect()
}

/// Frames cancelled after log line `from` (by the user's Cancel or by a newer request).
fn cancelled_since(app: &App, from: usize) -> usize {
    let lines = app.lines.lock().unwrap();
    lines[from.min(lines.len())..].iter().filter(|l| l.starts_with("event cancelled ")).count()
}

/// Waits for what the window does after log line `from` to end in Hair Lighting: a lit
/// picture on screen, nothing after it, and a status line saying it is done and containing
/// `words`. The status line alone is not enough (the earlier attempt's status named the new
/// colour over an older picture), nor is the event alone (a preview may follow it).
fn wait_lit(x: &Xvfb, app: &App, scene: &Scene, from: usize, what: &str, words: &str) -> (String, Vec<u8>) {
    wait_for(&format!("{what}: a Hair Lighting picture"), 90, || {
        (shown_since(app, from).last().map(String::as_str) == Some("hair-lighting")).then_some(())
    });
    let status = wait_for(&format!("{what}: the status line saying it is done"), 20, || {
        app.status().filter(|t| t.starts_with("hair lighting done") && t.contains(words))
    });
    let picture = settled(x, app, scene);
    let shown = shown_since(app, from);
    assert_eq!(
        shown.last().map(String::as_str),
        Some("hair-lighting"),
        "{what}: the pictures shown were {shown:?}, the last not lit; log:\n{}",
        app.log()
    );
    (status, picture)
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
    let lit_status = wait_for("the hair lighting", 60, || app.status().filter(|t| t.starts_with("hair lighting done")));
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

    // Colour: pick a hue in the colour dialog; the hair's hue follows, in Hair Lighting.
    let before_colour = mark(&app);
    app.menu(&x, "Parameters", "Colour…");
    wait_for("the colour picker", 20, || app.rect("picker", "Hair colour"));
    // A new egui window lays itself out in an invisible first pass, then moves: wait, re-read.
    std::thread::sleep(Duration::from_millis(400));
    let picker = app.rect("hue", "Hair colour").unwrap();
    let dialog = app.rect("dialog", "Hair colour").unwrap();
    let opened = settled(&x, &app, &scene);
    // Opening the picker changes nothing: it must not start a render of the same colour.
    assert!(
        shown_since(&app, before_colour).is_empty(),
        "opening the colour dialog showed {:?}",
        shown_since(&app, before_colour)
    );
    // Drag along the hue bar from half its width to 2/3 (blue), in steps, as a person picks
    // a colour: each step recolours the preview; Hair Lighting follows once, on release.
    let from = mark(&app);
    let hy = (picker.1 + picker.3 / 2).to_string();
    let at = |f: f64| ((picker.0 as f64 + picker.2 as f64 * f) as i32).to_string();
    x.xdotool(&["mousemove", "--window", &app.id, &at(0.5), &hy, "mousedown", "1"]);
    for f in [0.55, 0.6, 0.63, 2.0 / 3.0] {
        std::thread::sleep(Duration::from_millis(120));
        x.xdotool(&["mousemove", "--window", &app.id, &at(f), &hy]);
    }
    std::thread::sleep(Duration::from_millis(150));
    x.xdotool(&["mouseup", "1"]);
    let (recoloured_status, recoloured) = wait_lit(&x, &app, &scene, from, "the recoloured hair", "colour #");
    keep("4-recoloured", &scene, &recoloured);
    let shown = shown_since(&app, from);
    assert!(
        shown.iter().filter(|p| *p == "hair-lighting").count() == 1 && shown.contains(&"preview".to_string()),
        "picking a colour showed {shown:?}: previews while dragging, then one Hair Lighting picture"
    );
    let cancelled = cancelled_since(&app, from);
    assert_eq!(
        cancelled, 0,
        "picking a colour cancelled {cancelled} renders: a slow render started before the colour settled"
    );
    let hex = |t: &str| t.find("colour #").map(|i| t[i..i + 14].to_string());
    assert!(
        hex(&lit_status).is_some() && hex(&recoloured_status).is_some() && hex(&recoloured_status) != hex(&lit_status),
        "the status line does not name the new colour: {recoloured_status:?} (before: {lit_status:?})"
    );
    // Compare outside the dialog only: its own swatch changes colour too.
    let (blank_a, blank_b) = (blank(&opened, &scene, dialog), blank(&recoloured, &scene, dialog));
    let (h0, h1, n) = hue_of_changed(&blank_a, &blank_b);
    let dh = (h1 - h0).abs().min(360.0 - (h1 - h0).abs());
    assert!(n > 2000 && dh > 40.0, "the hair's hue went from {h0:.0}° to {h1:.0}° over {n} pixels");

    // Length: the dialog says its slider is a multiplier; the slider's left end regrows the
    // hair at 0.3 of the style's length, lit again (the window is still in Hair Lighting).
    app.menu(&x, "Parameters", "Length…");
    wait_for("the length slider", 20, || app.rect("slider", "× style length"));
    std::thread::sleep(Duration::from_millis(400));
    let slider = app.rect("slider", "× style length").unwrap();
    let lengths = app.rect("dialog", "Hair length multiplier").unwrap();
    let (sx, sy) = ((slider.0 + 2).to_string(), (slider.1 + slider.3 / 2).to_string());
    let from = mark(&app);
    x.xdotool(&["mousemove", "--window", &app.id, &sx, &sy, "mousedown", "1", "sleep", "0.15", "mouseup", "1"]);
    let (regrown, shorter) = wait_lit(&x, &app, &scene, from, "the shorter hair", "0.30× length");
    assert!(hex(&regrown) == hex(&recoloured_status), "regrowing lost the colour: {regrown:?}");
    keep("7-shorter", &scene, &shorter);
    let cover = |rgb: &[u8]| blank(&blank(rgb, &scene, dialog), &scene, lengths);
    let changed = differing(&cover(&recoloured), &cover(&shorter), 24);
    assert!(changed > 1000, "regrowing at 0.3× length changed only {changed} pixels");

    // A drag over the head (beside the dialogs) turns it in the preview; when it ends the
    // window goes back to Hair Lighting.
    let (dx, dy) = (scene.x + scene.w / 4, scene.y + scene.h / 2);
    let inside =
        |d: (i32, i32, i32, i32), x: i32, y: i32| (d.0..d.0 + d.2).contains(&x) && (d.1..d.1 + d.3).contains(&y);
    for d in [dialog, lengths] {
        assert!(!inside(d, dx, dy) && !inside(d, dx + 60, dy), "the drag would cross a dialog at {d:?}");
    }
    let from = mark(&app);
    x.xdotool(&["mousemove", "--window", &app.id, &dx.to_string(), &dy.to_string(), "mousedown", "1"]);
    for step in 1..=6 {
        std::thread::sleep(Duration::from_millis(60));
        x.xdotool(&["mousemove", "--window", &app.id, &(dx + step * 10).to_string(), &dy.to_string()]);
    }
    std::thread::sleep(Duration::from_millis(200));
    x.xdotool(&["mouseup", "1"]);
    let (_, turned_lit) = wait_lit(&x, &app, &scene, from, "the turned head", "0.30× length");
    keep("8-turned-lit", &scene, &turned_lit);
    let shown = shown_since(&app, from);
    assert!(shown.contains(&"preview".to_string()), "the drag showed no preview: {shown:?}");

    app.menu(&x, "File", "Quit");
    let status = app.wait_exit(20);
    assert!(status.success(), "face.lua exited with {status}; stderr:\n{}", app.log());
}
