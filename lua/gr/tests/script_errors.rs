//! Script errors name the file and line, without rendering anything (no accelerator is
//! registered here; renders are tested end to end in the workspace's `tests/`).

use std::path::PathBuf;
use std::sync::Arc;

use grsh_engine::Registry;
use grsh_gr::{ScriptError, Session, SessionOptions};

fn run(name: &str, source: &str) -> Result<grsh_gr::RunOutcome, String> {
    let dir = std::env::temp_dir().join(format!("grsh-gr-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path: PathBuf = dir.join(format!("{name}.lua"));
    std::fs::write(&path, source).unwrap();
    let session =
        Session::new(Arc::new(Registry::new()), SessionOptions { quiet: true, ..Default::default() }).unwrap();
    let r = session.run_file(&path, &[]).map_err(|e| match e {
        ScriptError::Lua { message, .. } => message,
        other => other.to_string(),
    });
    std::fs::remove_dir_all(&dir).ok();
    r
}

fn err(name: &str, source: &str) -> String {
    run(name, source).expect_err("the script should fail")
}

#[test]
fn errors_carry_file_and_line() {
    let e = err("arity", "\n\nm = gr.material({1,1,1}, {0,0,0})\n");
    assert!(e.contains("arity.lua:3:"), "{e}");
    assert!(e.contains("gr.material expects 3 arguments"), "{e}");

    let e = err("type", "local n = gr.node('a')\nn:translate(1, 'two', 3)\n");
    assert!(e.contains("type.lua:2:"), "{e}");
    assert!(e.contains("node:translate: argument 2 (y) must be a number, got string \"two\""), "{e}");

    let e = err("unknown", "x = 1\ns = gr.spher('s')\n");
    assert!(e.contains("unknown.lua:2:"), "{e}");
    assert!(e.contains("gr.spher does not exist; did you mean gr.sphere"), "{e}");

    let e = err("method", "local n = gr.node('a')\nn:translat(1, 2, 3)\n");
    assert!(e.contains("method.lua:2:"), "{e}");
    assert!(e.contains("did you mean node:translate"), "{e}");

    let e = err("syntax", "x = = 1\n");
    assert!(e.contains("syntax.lua:1:"), "{e}");

    let e = err("nan", "local n = gr.node('a')\nn:scale(0/0, 1, 1)\n");
    assert!(e.contains("nan.lua:2:") && e.contains("finite"), "{e}");

    let e = err("raised", "local function f() error('boom') end\nf()\n");
    assert!(e.contains("raised.lua:1: boom"), "{e}");
}
