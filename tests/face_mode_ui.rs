//! examples/face.lua keeps the mode the user chose: in Hair Lighting, recolouring the hair
//! and regrowing it at another length each put a new Hair Lighting picture on screen (no
//! preview in between), and the status line then describes the new picture, not the old
//! one. The Length dialog says that its slider is a multiplier.
//!
//! Which mode made each picture comes from the window's `GRSH_UI_LAYOUT` hook, one
//! `event done <job> <preset>` line per finished picture shown.

mod common;

use std::process::Command;
use std::time::Duration;

use common::x11::{wait_for, App, Xvfb};
use common::*;

const TITLE: &str = "grsh face demo";

/// The presets of the pictures shown after the first `from` lines of the log.
fn shown_since(app: &App, from: usize) -> Vec<String> {
    let lines = app.lines.lock().unwrap();
    lines[from.min(lines.len())..]
        .iter()
        .filter_map(|l| l.strip_prefix("event done ")?.split(' ').nth(1).map(str::to_string))
        .collect()
}

fn log_len(app: &App) -> usize {
    app.lines.lock().unwrap().len()
}

/// Waits for a Hair Lighting picture shown after line `from` and a status line saying it is
/// done and containing `words`; then checks that no other mode's picture came in between.
fn wait_lit(app: &App, from: usize, what: &str, words: &str) -> String {
    wait_for(what, 60, || shown_since(app, from).iter().any(|p| p == "hair-lighting").then_some(()));
    let status = wait_for(&format!("{what}: the status line"), 20, || {
        app.status().filter(|t| t.starts_with("hair lighting done") && t.contains(words))
    });
    let shown = shown_since(app, from);
    assert!(shown.iter().all(|p| p == "hair-lighting"), "{what}: pictures shown {shown:?}; log:\n{}", app.log());
    status
}

#[test]
fn recolouring_and_regrowing_keep_hair_lighting_and_length_is_a_multiplier() {
    let x = Xvfb::start();
    let s = Scratch::new("face-mode-ui");
    let face = project().join("examples/face.lua");
    let mut command = Command::new(env!("CARGO_BIN_EXE_grsh"));
    command.arg(face.to_str().unwrap()).current_dir(s.path());
    let mut app = App::launch(&x, command, TITLE);
    wait_for("the first hair", 60, || app.status().filter(|t| t.contains("drag to turn")).map(drop));
    // Its preview on screen first: a preview still rendering when the button is pressed
    // is shown when it finishes, which is not what this test is about.
    wait_for("the first preview", 60, || shown_since(&app, 0).iter().any(|p| p == "preview").then_some(()));

    let from = log_len(&app);
    app.click(&x, "button", "Hair Lighting");
    let first = wait_lit(&app, from, "Hair Lighting", "colour #4d2e17");

    // Recolour: a hue at 2/3 of the picker's bar (blue).
    app.menu(&x, "Parameters", "Colour…");
    wait_for("the colour picker", 20, || app.rect("hue", "Hair colour"));
    // A new egui window lays itself out in an invisible first pass, then moves: wait, re-read.
    std::thread::sleep(Duration::from_millis(400));
    let picker = app.rect("hue", "Hair colour").unwrap();
    let from = log_len(&app);
    let (hx, hy) = ((picker.0 + picker.2 * 2 / 3).to_string(), (picker.1 + picker.3 / 2).to_string());
    x.xdotool(&["mousemove", "--window", &app.id, &hx, &hy, "mousedown", "1", "sleep", "0.15", "mouseup", "1"]);
    let recoloured = wait_lit(&app, from, "the recoloured hair", "colour #");
    assert!(
        !recoloured.contains("#4d2e17"),
        "the status line still names the old colour: {recoloured:?} (was {first:?})"
    );

    // Length: the dialog says the slider multiplies the style's length; its left end
    // regrows the hair at 0.3× and lights it again.
    app.menu(&x, "Parameters", "Length…");
    let dialog = wait_for("the length dialog", 20, || {
        let lines = app.lines.lock().unwrap();
        lines.iter().rev().find(|l| l.starts_with("layout dialog ") && l.contains("Hair length")).cloned()
    });
    assert!(dialog.contains("multiplier"), "the Length dialog is {dialog:?}");
    wait_for("the length slider", 20, || app.rect("slider", "× style length"));
    std::thread::sleep(Duration::from_millis(400));
    let slider = app.rect("slider", "× style length").unwrap();
    let from = log_len(&app);
    let (sx, sy) = ((slider.0 + 2).to_string(), (slider.1 + slider.3 / 2).to_string());
    x.xdotool(&["mousemove", "--window", &app.id, &sx, &sy, "mousedown", "1", "sleep", "0.15", "mouseup", "1"]);
    let regrown = wait_lit(&app, from, "the shorter hair", "0.30× length");
    assert!(regrown.contains(&recoloured[recoloured.find("colour #").unwrap()..][..14]), "{regrown:?}");

    app.menu(&x, "File", "Quit");
    let status = app.wait_exit(20);
    assert!(status.success(), "face.lua exited with {status}; stderr:\n{}", app.log());
}
