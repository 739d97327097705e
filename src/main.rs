//! The `grsh` command. All of it lives in the library so that other binaries (a user's
//! own, with extra plugins) can run the same shell.

fn main() -> std::process::ExitCode {
    grsh::main_with(|_registry| Ok(()))
}
