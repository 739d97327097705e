//! The `ui` module in a real window under a private Xvfb: a button's callback runs (a
//! marker file, and the scene turning from blue to red in an `xwd` screenshot), a failing
//! callback leaves the loop alive, a frame renders off the UI thread and shows, a long ray
//! trace shows progress, leaves the window responsive and stops on Cancel, a slider reports
//! when let go, and File → Quit exits with status 0.

mod common;

use std::io::Read;
use std::process::Command;
use std::time::Duration;

use common::x11::{wait_for, App, Xvfb};
use common::*;

#[test]
fn a_window_runs_callbacks_dialogs_and_frames_under_xvfb() {
    let x = Xvfb::start();
    let s = Scratch::new("ui-window");
    let marker = s.path().join("pressed.txt");
    let length_file = s.path().join("length.txt");
    let framed = s.path().join("framed.txt");
    let title = format!("grsh-ui smoke {}", std::process::id());
    let script = s.path().join("smoke.lua");
    std::fs::write(
        &script,
        format!(
            r#"
local win = ui.window{{ title = {title:?}, width = 480, height = 360 }}
local function solid(r, g, b) return ui.image(8, 8, function() return r, g, b end) end
win:menu('File', {{ {{'Quit', function() win:quit() end}} }})
win:button('Press me', function()
  local f = assert(io.open({marker:?}, 'w')); f:write('pressed'); f:close()
  win:show(solid(1, 0, 0)); win:status('pressed')
end)
win:button('Touch', function()
  local f = assert(io.open({marker:?}, 'w')); f:write('touched'); f:close()
end)
win:button('Fail', function() error('this callback fails on purpose') end)
win:button('Frame', function()
  local s = gr.nh_sphere('ball', {{0, 0, 0}}, 1)
  s:set_material(gr.material({{0, 1, 0}}, {{0, 0, 0}}, 1))
  local root = gr.node('root'); root:add_child(s)
  local frame = gr.frame(root, {{0, 0, 4}}, {{0, 0, -1}}, {{0, 1, 0}}, 50, {{1, 1, 1}}, {{}}, {{mode = 'preview'}})
  win:show(frame, function(img)
    local f = assert(io.open({framed:?}, 'w')); f:write(img:width() .. 'x' .. img:height()); f:close()
  end)
end)
win:button('Slow', function()
  local s = gr.nh_sphere('ball', {{0, 0, 0}}, 1)
  local root = gr.node('root'); root:add_child(s)
  win:show(gr.frame(root, {{0, 0, 4}}, {{0, 0, -1}}, {{0, 1, 0}}, 50, {{0.2, 0.2, 0.2}},
                    {{gr.light({{3, 3, 3}}, {{1, 1, 1}}, {{1, 0, 0}})}}, {{mode = 'raytrace'}}))
end)
win:menu('Parameters', {{ {{'Length…', function()
  win:slider_dialog{{ title = 'Length', sliders = {{ {{'length', 0, 2, 1.0}} }}, on_change = function(v)
    local f = assert(io.open({length:?}, 'w')); f:write(tostring(v.length)); f:close()
  end }}
end}} }})
win:status('ready')
win:show(solid(0, 0, 1))
win:run()
print('bye')
"#,
            marker = marker.to_str().unwrap(),
            length = length_file.to_str().unwrap(),
            framed = framed.to_str().unwrap(),
        ),
    )
    .unwrap();

    let mut command = Command::new(env!("CARGO_BIN_EXE_grsh"));
    command.args(["--samples", "1024"]).arg(&script).current_dir(s.path());
    let mut app = App::launch(&x, command, &title);
    let scene = wait_for("the scene's layout line", 20, || app.centre("image", "scene"));
    let (wx, wy) = app.origin;
    let before = wait_for("a blue scene", 10, || {
        let p = x.screenshot().pixel(wx + scene.0, wy + scene.1);
        (p[2] > 200 && p[0] < 50).then_some(p)
    });
    app.click(&x, "button", "Press me");
    wait_for("the button's callback to write its marker", 10, || marker.exists().then_some(()));
    let after = wait_for("the scene to turn red", 10, || {
        let p = x.screenshot().pixel(wx + scene.0, wy + scene.1);
        (p[0] > 200 && p[2] < 50).then_some(p)
    });
    eprintln!("scene centre before {before:?}, after {after:?}");

    // A callback that raises an error must not end the loop (the rest of the test needs it
    // alive), and its message reaches the status line.
    app.click(&x, "button", "Fail");
    wait_for("the error in the status line", 10, || app.status().filter(|s| s.contains("fails on purpose")).map(drop));

    // A frame renders on the render thread at the scene's size and then shows: a green ball.
    app.click(&x, "button", "Frame");
    let size = wait_for("the frame's on_done", 20, || std::fs::read_to_string(&framed).ok());
    let area = app.rect("area", "scene").unwrap();
    assert_eq!(size, format!("{}x{}", area.2, area.3), "the frame was not rendered at the scene's size");
    wait_for("a green ball", 10, || {
        let p = x.screenshot().pixel(wx + area.0 + area.2 / 2, wy + area.1 + area.3 / 2);
        (p[1] > 150 && p[0] < 80 && p[2] < 80).then_some(())
    });

    // A long ray trace (the test runs grsh with 1024 samples per pixel) runs off the UI
    // thread: the status line shows its progress and a Cancel button, the window keeps
    // answering (another button's callback runs meanwhile), and Cancel stops it.
    let _ = std::fs::remove_file(&marker);
    app.click(&x, "button", "Slow");
    wait_for("the progress bar's Cancel button", 20, || app.rect("button", "Cancel"));
    app.click(&x, "button", "Touch");
    wait_for("a callback while the ray trace runs", 10, || marker.exists().then_some(()));
    app.click(&x, "button", "Cancel");
    wait_for("the ray trace to stop", 10, || app.status().filter(|s| s.contains("ray tracing cancelled")).map(drop));

    // A slider dialog from a menu: pressing the slider's left end and letting go reports a small value.
    app.menu(&x, "Parameters", "Length…");
    wait_for("the length slider", 10, || app.rect("slider", "length"));
    // A new egui window lays itself out in an invisible first pass, then moves: wait, re-read.
    std::thread::sleep(Duration::from_millis(400));
    let slider = app.rect("slider", "length").unwrap();
    // A slider ignores a press and release that arrive in the same frame: hold the button a moment.
    let (sx, sy) = ((slider.0 + 3).to_string(), (slider.1 + slider.3 / 2).to_string());
    x.xdotool(&["mousemove", "--window", &app.id, &sx, &sy, "mousedown", "1", "sleep", "0.15", "mouseup", "1"]);
    let length: f64 = wait_for("on_change to write the length", 10, || {
        std::fs::read_to_string(&length_file).ok().and_then(|s| s.trim().parse().ok())
    });
    assert!(length < 0.3, "clicking the slider's left end gave length {length}");

    app.menu(&x, "File", "Quit");
    let status = app.wait_exit(15);
    let mut stdout = String::new();
    app.child.0.stdout.take().unwrap().read_to_string(&mut stdout).unwrap();
    assert!(status.success(), "grsh exited with {status}; stderr:\n{}", app.log());
    assert!(stdout.contains("bye"), "win:run() did not return normally; stdout: {stdout}");
    // A script that ran a window did its work: the shell does not complain that it wrote
    // no image.
    assert!(!app.log().contains("made no gr.render call"), "stderr:\n{}", app.log());
}
