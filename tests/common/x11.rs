//! Window tests under a private Xvfb: start the server, launch `grsh` on a script with the
//! layout hook on (`GRSH_UI_LAYOUT=1` prints every widget's rectangle), click and drag
//! with xdotool, and read the screen back with xwd.
//!
//! Needs `Xvfb`, `xdotool` and `xwd` (scripts/setup.sh installs them); a test fails with
//! that message when one is missing, never skips.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub struct Kill(pub Child);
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

pub fn wait_for<T>(what: &str, secs: u64, mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < end, "timed out after {secs} s waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Does `act` (a click) and waits up to `secs` for `done`; does it again, up to `attempts`
/// times, when nothing happened. Under load a freshly opened egui window may still be
/// moving when a click arrives, and the click lands beside the widget: that is the test
/// missing, not the program failing, so the click is repeated. The program's response is
/// still required within the attempts.
pub fn act_until<T>(
    what: &str,
    attempts: u32,
    secs: u64,
    mut act: impl FnMut(),
    mut done: impl FnMut() -> Option<T>,
) -> T {
    for _ in 0..attempts {
        act();
        let end = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < end {
            if let Some(v) = done() {
                return v;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    panic!("{what}: nothing happened after {attempts} tries of {secs} s each");
}

/// A private X server on a free display number, stopped when dropped.
pub struct Xvfb {
    pub display: String,
    server: Kill,
}

impl Drop for Xvfb {
    /// Asks the server to stop with SIGTERM first, so that it removes its socket and lock
    /// file and its display number can be used again; `Kill` then reaps it, or kills it if
    /// it has not gone within two seconds.
    fn drop(&mut self) {
        let pid = self.server.0.id().to_string();
        let _ = Command::new("kill").args(["-TERM", &pid]).stderr(Stdio::null()).status();
        let end = Instant::now() + Duration::from_secs(2);
        while Instant::now() < end {
            if let Ok(Some(_)) = self.server.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Xvfb {
    pub fn start() -> Xvfb {
        let missing: Vec<&str> = ["Xvfb", "xdotool", "xwd"].into_iter().filter(|t| !have(t)).collect();
        assert!(
            missing.is_empty(),
            "window tests need {missing:?} on PATH: run scripts/setup.sh, or apt-get install xvfb xauth \
             xdotool x11-apps libxcursor1 libxi6 libxkbcommon-x11-0"
        );
        // Parallel tests each take their own display; the lock file is the reservation.
        static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let base = 90 + (std::process::id() % 100) * 3;
        let n = (0..300)
            .map(|k| base + (NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + k) % 300)
            .find(|n| {
                !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() && !Path::new(&format!("/tmp/.X{n}-lock")).exists()
            })
            .expect("a free X display number");
        let display = format!(":{n}");
        let server = Kill(
            Command::new("Xvfb")
                // `-noreset`: by default an X server resets when its last client leaves, and
                // the reset drops any client whose connection it has not yet answered, whose
                // XOpenDisplay then fails. The readiness probe below and the window search
                // in `App::launch` connect and leave again and again while the window is
                // starting, so without it the window could land in a reset and exit with
                // "Failed to open connection to X server" (seen twice in fresh-clone CI).
                .args([&display, "-screen", "0", "1024x768x24", "-nolisten", "tcp", "-noreset"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("start Xvfb"),
        );
        wait_for("the Xvfb socket", 10, || Path::new(&format!("/tmp/.X11-unix/X{n}")).exists().then_some(()));
        // The socket can be there before the server accepts connections: a window
        // started then exits with "Failed to open connection to X server" (seen once in a
        // fresh clone's CI run). A client that connects and asks something is the test.
        wait_for("the X server to accept a client", 10, || {
            Command::new("xdotool")
                .arg("getdisplaygeometry")
                .env("DISPLAY", &display)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .ok()
                .filter(|s| s.success())
                .map(drop)
        });
        Xvfb { display, server }
    }

    pub fn xdotool(&self, args: &[&str]) -> String {
        let out = Command::new("xdotool").args(args).env("DISPLAY", &self.display).output().expect("run xdotool");
        assert!(out.status.success(), "xdotool {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// A root-window screenshot via `xwd`.
    pub fn screenshot(&self) -> Shot {
        let out = Command::new("xwd").args(["-root", "-silent"]).env("DISPLAY", &self.display).output().expect("xwd");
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
                let (r, g, b) =
                    if byte_order == 0 { (p[2], p[1], p[0]) } else { (p[step - 3], p[step - 2], p[step - 1]) };
                rgb.extend([r, g, b]);
            }
        }
        Shot { width, height, rgb }
    }
}

/// A screenshot, 8-bit RGB, row 0 the top.
pub struct Shot {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Shot {
    pub fn pixel(&self, x: i32, y: i32) -> [u8; 3] {
        let i = (y as usize * self.width + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The pixels of a rectangle (screen coordinates), row by row.
    pub fn crop(&self, x: i32, y: i32, w: i32, h: i32) -> Vec<u8> {
        let mut out = Vec::with_capacity((w * h * 3) as usize);
        for row in y..y + h {
            let i = (row as usize * self.width + x as usize) * 3;
            out.extend_from_slice(&self.rgb[i..i + w as usize * 3]);
        }
        out
    }
}

/// Pixels of two equally sized RGB buffers that differ by more than `tolerance` in a channel.
pub fn differing(a: &[u8], b: &[u8], tolerance: u8) -> usize {
    a.chunks(3)
        .zip(b.chunks(3))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > tolerance))
        .count()
}

/// A running `grsh` window: its stderr lines (layout lines among them) and its X window.
pub struct App {
    pub child: Kill,
    pub lines: Arc<Mutex<Vec<String>>>,
    reader: Option<std::thread::JoinHandle<()>>,
    pub id: String,
    /// The window's top-left corner on the screen.
    pub origin: (i32, i32),
}

impl App {
    /// Starts `command` (stderr piped) on the display and waits for its window, found by title.
    pub fn launch(x: &Xvfb, mut command: Command, title: &str) -> App {
        let mut child = command
            .env("DISPLAY", &x.display)
            .env("GRSH_UI_LAYOUT", "1")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the window");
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
        let mut app = App { child: Kill(child), lines, reader: Some(reader), id: String::new(), origin: (0, 0) };
        let id = wait_for("the window", 60, || {
            if let Ok(Some(status)) = app.child.0.try_wait() {
                panic!("the window exited early with {status}; stderr:\n{}", app.log());
            }
            let out =
                Command::new("xdotool").args(["search", "--name", title]).env("DISPLAY", &x.display).output().ok()?;
            String::from_utf8_lossy(&out.stdout).lines().next().map(str::to_string)
        });
        let geometry = x.xdotool(&["getwindowgeometry", "--shell", &id]);
        let field = |k: &str| -> i32 {
            geometry.lines().find_map(|l| l.strip_prefix(&format!("{k}="))).and_then(|v| v.parse().ok()).unwrap()
        };
        app.origin = (field("X"), field("Y"));
        app.id = id;
        app
    }

    pub fn log(&self) -> String {
        self.lines.lock().unwrap().join("\n")
    }

    /// The last `layout <kind> x y w h <label>` line for a widget: x, y, w, h, window-relative.
    pub fn rect(&self, kind: &str, label: &str) -> Option<(i32, i32, i32, i32)> {
        let lines = self.lines.lock().unwrap();
        lines.iter().rev().find_map(|l| {
            let mut f = l.splitn(7, ' ');
            if f.next() != Some("layout") || f.next() != Some(kind) {
                return None;
            }
            let n: Vec<i32> = (0..4).map(|_| f.next().and_then(|v| v.parse().ok())).collect::<Option<_>>()?;
            (f.next().unwrap_or("") == label).then(|| (n[0], n[1], n[2], n[3]))
        })
    }

    /// The last status-line text the layout hook printed.
    pub fn status(&self) -> Option<String> {
        let lines = self.lines.lock().unwrap();
        lines
            .iter()
            .rev()
            .find_map(|l| l.strip_prefix("layout status ").map(|r| r.splitn(5, ' ').nth(4).unwrap_or("").to_string()))
    }

    pub fn centre(&self, kind: &str, label: &str) -> Option<(i32, i32)> {
        self.rect(kind, label).map(|r| (r.0 + r.2 / 2, r.1 + r.3 / 2))
    }

    /// Waits for a widget's layout line, then clicks its centre.
    pub fn click(&self, x: &Xvfb, kind: &str, label: &str) {
        let at = wait_for(&format!("the {kind} `{label}`"), 20, || self.centre(kind, label));
        x.xdotool(&["mousemove", "--window", &self.id, &at.0.to_string(), &at.1.to_string(), "click", "1"]);
    }

    /// Picks `item` from the menu `menu`.
    pub fn menu(&self, x: &Xvfb, menu: &str, item: &str) {
        self.click(x, "menu", menu);
        self.click(x, "item", item);
    }

    /// Waits for the process to end and returns its status.
    pub fn wait_exit(&mut self, secs: u64) -> ExitStatus {
        let status = wait_for("the window to exit", secs, || self.child.0.try_wait().unwrap());
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        status
    }
}
