//! Runs a Lua script with the `ui` module loaded: `grsh-ui-demo script.lua [args…]`
//! (the extra arguments are in the global `arg`, as in `lua`).

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(script) = args.next() else {
        eprintln!("usage: grsh-ui-demo SCRIPT.lua [ARGS…]");
        std::process::exit(2);
    };
    let lua = mlua::Lua::new();
    let run = || -> mlua::Result<()> {
        grsh_ui::register(&lua)?;
        let arg = lua.create_sequence_from(args)?;
        lua.globals().set("arg", arg)?;
        let src = std::fs::read_to_string(&script).map_err(mlua::Error::external)?;
        lua.load(src).set_name(format!("@{script}")).exec()
    };
    if let Err(e) = run() {
        eprintln!("grsh-ui-demo: {e}");
        std::process::exit(1);
    }
}
