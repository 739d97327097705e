//! examples/face.lua's Path Trace in a real window under a private Xvfb: the picture
//! refines on screen pass by pass, and Cancel stops the render within half a second.
//! (A test file of its own, so no other window test competes for the cores while the
//! cancel is timed.)

mod common;

use std::process::Command;
use std::time::{Duration, Instant};

use common::x11::{differing, wait_for, App, Xvfb};
use common::*;

const TITLE: &str = "grsh face demo";

fn refinements(app: &App) -> Vec<u32> {
    let lines = app.lines.lock().unwrap();
    lines.iter().filter_map(|l| l.strip_prefix("event refined ")?.split(' ').nth(1)?.parse().ok()).collect()
}

#[test]
fn path_trace_refines_on_screen_and_cancel_stops_it_within_half_a_second() {
    let x = Xvfb::start();
    let s = Scratch::new("face-path-ui");
    let face = project().join("examples/face.lua");
    let mut command = Command::new(env!("CARGO_BIN_EXE_grsh"));
    command.arg(face.to_str().unwrap()).current_dir(s.path());
    let mut app = App::launch(&x, command, TITLE);
    wait_for("the first hair", 60, || app.status().filter(|t| t.contains("drag to turn")).map(drop));
    let area = wait_for("the scene image", 30, || app.rect("image", "scene"));
    let crop = |app: &App| x.screenshot().crop(app.origin.0 + area.0, app.origin.1 + area.1, area.2, area.3);
    std::thread::sleep(Duration::from_millis(300));
    let preview = crop(&app);

    app.click(&x, "button", "Path Trace");
    // Two passes on screen, each a finer picture than the last, and the first already
    // different from the preview.
    wait_for("the first refinement", 90, || (!refinements(&app).is_empty()).then_some(()));
    std::thread::sleep(Duration::from_millis(300));
    let first = crop(&app);
    let changed = differing(&preview, &first, 24);
    assert!(changed > 2000, "the first path-traced pass changed only {changed} pixels of the preview");
    wait_for("a second refinement", 90, || (refinements(&app).len() >= 2).then_some(()));
    let samples = refinements(&app);
    assert!(samples.windows(2).all(|w| w[0] < w[1]), "refinements went {samples:?}");

    // Cancel, while passes remain: the render stops within 0.5 s, and nothing refines
    // after it.
    wait_for("the progress bar's Cancel button", 30, || app.rect("button", "Cancel"));
    let before = refinements(&app).len();
    let clicked = Instant::now();
    app.click(&x, "button", "Cancel");
    wait_for("the cancel", 10, || {
        app.lines.lock().unwrap().iter().any(|l| l.starts_with("event cancelled")).then_some(())
    });
    let took = clicked.elapsed();
    assert!(
        refinements(&app).len() < 7,
        "all passes finished before Cancel was pressed ({before} refinements): the test did not cancel anything"
    );
    assert!(took <= Duration::from_millis(500), "Cancel took {took:?} to stop the path tracer");
    std::thread::sleep(Duration::from_millis(800));
    let after = refinements(&app).len();
    assert!(after <= before + 1, "{} refinements arrived after Cancel", after - before);
    wait_for("the status line to say so", 10, || app.status().filter(|t| t.contains("cancelled")).map(drop));

    app.menu(&x, "File", "Quit");
    let status = app.wait_exit(20);
    assert!(status.success(), "face.lua exited with {status}; stderr:\n{}", app.log());
}
