//! What SIGINT, SIGTERM and SIGHUP do to a running `grsh`: remove the temporary files of
//! the writes in flight (a `node:write_strands` of a big groom can have hundreds of
//! megabytes in one), then die of the same signal, so that a shell or a batch system sees
//! the usual "killed by SIGINT" status.
//!
//! SIGPIPE does the same, as for `cat` or `yes`: `grsh --plugins | head -1` or a script
//! printing into a pipe whose reader has gone ends quietly, killed by SIGPIPE. Rust's
//! runtime ignores SIGPIPE, so that the write fails instead and `println!` panics ("failed
//! printing to stdout: Broken pipe") with a backtrace. The handler for it, after its one
//! `write(2)`, waits in `pause(2)` (also async-signal-safe) until the cleanup thread ends
//! the process, so that the failed write never returns to the code that made it.
//!
//! A signal handler may call only async-signal-safe functions, and removing the
//! temporaries takes a lock and allocates, so the work is split in two:
//!
//! - the handler itself does one `write(2)` of the signal's number into a pipe (the
//!   "self-pipe" pattern; `write` is async-signal-safe, and the pipe's write end is
//!   non-blocking, so a full pipe drops the byte instead of hanging the handler);
//! - a thread started at installation blocks in `read(2)` on the other end. When a
//!   number arrives it calls [`grsh_engine::output::remove_temporaries_before_exit`],
//!   which deletes every registered temporary and keeps the registry locked so that no
//!   new one can appear, then restores the default action and sends the signal to the
//!   process again. Should that not end it, `_exit` does, with the shell's `128 + N`.
//!
//! Work in progress (a render, Lua) is not unwound: the process ends without running
//! destructors, which is what the default action would have done anyway.

use std::sync::atomic::{AtomicI32, Ordering};

/// The pipe's write end, for the handler; -1 until [`install`] has made it.
static PIPE_WRITE: AtomicI32 = AtomicI32::new(-1);

/// A signal grsh handles, its handler, and whether an ignored disposition at start-up is
/// kept (the user's `nohup` or background job). SIGPIPE's is Rust's runtime's, not the
/// user's, so it is always replaced.
type Handled = (libc::c_int, extern "C" fn(libc::c_int), bool);

const HANDLED: [Handled; 4] = [
    (libc::SIGINT, on_signal, true),
    (libc::SIGTERM, on_signal, true),
    (libc::SIGHUP, on_signal, true),
    (libc::SIGPIPE, on_broken_pipe, false),
];

extern "C" fn on_signal(signal: libc::c_int) {
    let fd = PIPE_WRITE.load(Ordering::Relaxed);
    if fd >= 0 {
        let byte = signal as u8;
        // SAFETY: write(2) is async-signal-safe; the buffer is a live local byte.
        unsafe {
            libc::write(fd, (&byte as *const u8).cast(), 1);
        }
    }
}

extern "C" fn on_broken_pipe(signal: libc::c_int) {
    on_signal(signal);
    loop {
        // SAFETY: pause(2) is async-signal-safe and takes no arguments.
        unsafe {
            libc::pause();
        }
    }
}

/// Starts the cleanup thread and installs the handlers for SIGINT, SIGTERM, SIGHUP and
/// SIGPIPE ([`HANDLED`]).
pub fn install() -> std::io::Result<()> {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: `fds` has room for the two descriptors pipe2 writes.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let [read_end, write_end] = fds;
    // SAFETY: fcntl on a descriptor this function just opened.
    unsafe {
        let flags = libc::fcntl(write_end, libc::F_GETFL);
        libc::fcntl(write_end, libc::F_SETFL, flags | libc::O_NONBLOCK);
    }
    std::thread::Builder::new().name("grsh-signals".into()).spawn(move || wait_for_signal(read_end))?;
    PIPE_WRITE.store(write_end, Ordering::Relaxed);
    for (signal, handler, keep_ignored) in HANDLED {
        // SAFETY: plain sigaction calls with a zeroed, then filled, struct; the handlers
        // are `extern "C" fn(c_int)`s that only call write(2) and pause(2).
        unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            if keep_ignored
                && libc::sigaction(signal, std::ptr::null(), &mut old) == 0
                && old.sa_sigaction == libc::SIG_IGN
            {
                continue;
            }
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = handler as libc::sighandler_t;
            action.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut action.sa_mask);
            if libc::sigaction(signal, &action, std::ptr::null_mut()) != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
    }
    Ok(())
}

fn wait_for_signal(read_end: libc::c_int) {
    let mut byte = 0u8;
    loop {
        // SAFETY: reads one byte into a live local.
        let n = unsafe { libc::read(read_end, (&mut byte as *mut u8).cast(), 1) };
        if n == 1 {
            break;
        }
        if n < 0 && std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
            continue;
        }
        // The write end is never closed, so this does not happen; without a pipe there
        // is nothing to wait for.
        return;
    }
    let signal = libc::c_int::from(byte);
    grsh_engine::output::remove_temporaries_before_exit();
    // SAFETY: restoring the default action and re-sending the signal to this process;
    // `_exit` ends it without running destructors while other threads still work.
    unsafe {
        libc::signal(signal, libc::SIG_DFL);
        libc::kill(libc::getpid(), signal);
        libc::_exit(128 + signal);
    }
}

/// Ends the process a second after `seconds` from now, for `--time-limit`: the Lua hook
/// stops Lua code at the limit with a better message, but it cannot stop a render in
/// progress, a long C function (`string.rep`) or a script that catches its error.
pub fn watchdog(seconds: f64, script: &std::path::Path) {
    let script = script.display().to_string();
    let grace = std::time::Duration::from_secs_f64(seconds + 1.0);
    let _ = std::thread::Builder::new().name("grsh-time-limit".into()).spawn(move || {
        std::thread::sleep(grace);
        grsh_engine::output::remove_temporaries_before_exit();
        eprintln!("grsh: error: {script} ran past its time limit of {seconds} s (--time-limit); stopped");
        // SAFETY: ends the process without unwinding the threads still at work.
        unsafe { libc::_exit(1) }
    });
}
