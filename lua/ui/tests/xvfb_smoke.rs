//! Opens a real window under a private Xvfb, presses a button with xdotool, checks the callback ran
//! (a marker file, and the scene turning from blue to red in an `xwd` screenshot), then quits through
//! the File menu and expects exit status 0.
//!
//! Needs `Xvfb`, `xdotool` and `xwd` (apt: xvfb xauth xdotool x11-apps libxcursor1 libxi6
//! libxkbcommon-x11-0); fails with that message when they are missing.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn have(tool: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {tool}"))
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn wait_for<T>(what: &str, secs: u64, mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < end, "timed out after {secs} s waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn xdotool(display: &str, args: &[&str]) -> String {
    let out = Command::new("xdotool").args(args).env("DISPLAY", display).output().expect("run xdotool");
    assert!(out.status.success(), "xdotool {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A root-window screenshot via `xwd`, decoded to (width, height, rgb8).
fn screenshot(display: &str) -> (usize, usize, Vec<u8>) {
    let out = Command::new("xwd").args(["-root", "-silent"]).env("DISPLAY", display).output().expect("run xwd");
    assert!(out.status.success(), "xwd failed: {}", String::from_utf8_lossy(&out.stderr));
    let d = out.stdout;
    let u = |i: usize| u32::from_be_bytes(d[i * 4..i * 4 + 4].try_into().unwrap()) as usize;
    let (header, width, height, byte_order, bpp, bpl, ncolours) = (u(0), u(4), u(5), u(7), u(11), u(12), u(19));
    // Xvfb at depth 24 reports 24 bits per pixel, packed, with rows padded to `bpl`.
    let step = bpp / 8;
    assert!(step == 3 || step == 4, "unexpected xwd bits_per_pixel {bpp}");
    let base = header + ncolours * 12;
    let mut rgb = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        for x in 0..width {
            let p = &d[base + y * bpl + x * step..][..step];
            let (r, g, b) = if byte_order == 0 { (p[2], p[1], p[0]) } else { (p[step - 3], p[step - 2], p[step - 1]) };
            rgb.extend([r, g, b]);
        }
    }
    (width, height, rgb)
}

fn pixel(shot: &(usize, usize, Vec<u8>), x: i32, y: i32) -> [u8; 3] {
    let i = (y as usize * shot.0 + x as usize) * 3;
    [shot.2[i], shot.2[i + 1], shot.2[i + 2]]
}

/// The last `layout <kind> x y w h <label>` line for a widget: its centre, window-relative.
fn centre(lines: &Mutex<Vec<String>>, kind: &str, label: &str) -> Option<(i32, i32)> {
    rect(lines, kind, label).map(|r| (r.0 + r.2 / 2, r.1 + r.3 / 2))
}

/// The last `layout <kind> x y w h <label>` line for a widget: x, y, w, h, window-relative.
fn rect(lines: &Mutex<Vec<String>>, kind: &str, label: &str) -> Option<(i32, i32, i32, i32)> {
    let lines = lines.lock().unwrap();
    lines.iter().rev().find_map(|l| {
        let mut f = l.splitn(7, ' ');
        if f.next() != Some("layout") || f.next() != Some(kind) {
            return None;
        }
        let n: Vec<i32> = (0..4).map(|_| f.next().and_then(|v| v.parse().ok())).collect::<Option<_>>()?;
        (f.next() == Some(label)).then(|| (n[0], n[1], n[2], n[3]))
    })
}

#[test]
fn press_a_button_under_xvfb() {
    let missing: Vec<&str> = ["Xvfb", "xdotool", "xwd"].into_iter().filter(|t| !have(t)).collect();
    assert!(
        missing.is_empty(),
        "the Xvfb smoke test needs {missing:?} on PATH: apt-get install xvfb xauth xdotool x11-apps \
         libxcursor1 libxi6 libxkbcommon-x11-0"
    );

    let n = (90..400)
        .find(|n| {
            !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() && !Path::new(&format!("/tmp/.X{n}-lock")).exists()
        })
        .expect("a free X display number");
    let display = format!(":{n}");
    let _xvfb = Kill(
        Command::new("Xvfb")
            .args([&display, "-screen", "0", "1024x768x24", "-nolisten", "tcp"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start Xvfb"),
    );
    wait_for("the Xvfb socket", 10, || Path::new(&format!("/tmp/.X11-unix/X{n}")).exists().then_some(()));

    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("xvfb-smoke-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let marker = dir.join("pressed.txt");
    let _ = std::fs::remove_file(&marker);
    let length_file = dir.join("length.txt");
    let _ = std::fs::remove_file(&length_file);
    let title = format!("grsh-ui smoke {}", std::process::id());
    let script = dir.join("smoke.lua");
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
win:button('Fail', function() error('this callback fails on purpose') end)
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
            length = length_file.to_str().unwrap()
        ),
    )
    .unwrap();

    let mut child = Command::new(env!("CARGO_BIN_EXE_grsh-ui-demo"))
        .arg(&script)
        .env("DISPLAY", &display)
        .env("GRSH_UI_LAYOUT", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start grsh-ui-demo");
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let reader = {
        let lines = lines.clone();
        let stderr = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for l in BufReader::new(stderr).lines().map_while(Result::ok) {
                lines.lock().unwrap().push(l);
            }
        })
    };
    let mut app = Kill(child);
    let log = || lines.lock().unwrap().join("\n");

    let button = wait_for("the button's layout line", 30, || centre(&lines, "button", "Press me"));
    let scene = wait_for("the scene's layout line", 10, || centre(&lines, "image", "scene"));
    let id = xdotool(&display, &["search", "--sync", "--name", &title]).lines().next().unwrap().to_string();
    let geometry = xdotool(&display, &["getwindowgeometry", "--shell", &id]);
    let field = |k: &str| -> i32 {
        geometry.lines().find_map(|l| l.strip_prefix(&format!("{k}="))).and_then(|v| v.parse().ok()).unwrap()
    };
    let (wx, wy) = (field("X"), field("Y"));

    let before = wait_for("a blue scene", 10, || {
        let p = pixel(&screenshot(&display), wx + scene.0, wy + scene.1);
        (p[2] > 200 && p[0] < 50).then_some(p)
    });
    let click = |at: &(i32, i32)| {
        xdotool(&display, &["mousemove", "--window", &id, &at.0.to_string(), &at.1.to_string(), "click", "1"]);
    };
    click(&button);
    wait_for("the button's callback to write its marker", 10, || marker.exists().then_some(()));
    let after = wait_for("the scene to turn red", 10, || {
        let p = pixel(&screenshot(&display), wx + scene.0, wy + scene.1);
        (p[0] > 200 && p[2] < 50).then_some(p)
    });
    eprintln!("scene centre before {before:?}, after {after:?}");

    // A callback that raises an error must not end the loop (the rest of the test needs it alive).
    let fail = wait_for("the Fail button", 5, || centre(&lines, "button", "Fail"));
    click(&fail);
    wait_for("the error on stderr", 5, || log().contains("fails on purpose").then_some(()));

    // A slider dialog from a menu: clicking the slider's left end calls on_change with a small value.
    let params = wait_for("the Parameters menu", 5, || centre(&lines, "menu", "Parameters"));
    click(&params);
    let item = wait_for("the Length… item", 10, || centre(&lines, "item", "Length…"));
    click(&item);
    wait_for("the length slider", 10, || rect(&lines, "slider", "length"));
    // A new egui window lays itself out in an invisible first pass, then moves: wait, re-read.
    std::thread::sleep(Duration::from_millis(400));
    let slider = rect(&lines, "slider", "length").unwrap();
    // A slider ignores a press and release that arrive in the same frame: hold the button a moment.
    let (sx, sy) = ((slider.0 + 3).to_string(), (slider.1 + slider.3 / 2).to_string());
    xdotool(&display, &["mousemove", "--window", &id, &sx, &sy, "mousedown", "1", "sleep", "0.15", "mouseup", "1"]);
    let length: f64 = wait_for("on_change to write the length", 10, || {
        std::fs::read_to_string(&length_file).ok().and_then(|s| s.trim().parse().ok())
    });
    assert!(length < 0.3, "clicking the slider's left end gave length {length}");

    let file = wait_for("the File menu", 5, || centre(&lines, "menu", "File"));
    click(&file);
    let quit = wait_for("the Quit item", 10, || centre(&lines, "item", "Quit"));
    click(&quit);
    let status = wait_for("the demo to exit", 15, || app.0.try_wait().unwrap());
    reader.join().unwrap();
    let mut stdout = String::new();
    app.0.stdout.take().unwrap().read_to_string(&mut stdout).unwrap();
    assert!(status.success(), "grsh-ui-demo exited with {status}; stderr:\n{}", log());
    assert!(stdout.contains("bye"), "win:run() did not return normally; stdout: {stdout}");
}
