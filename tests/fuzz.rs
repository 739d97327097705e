//! The fuzz harness (`grsh-fuzz`, src/bin/grsh-fuzz.rs) catches what it exists to catch:
//! a panic that a Lua `pcall` swallows, and an abort, each with the input saved; and the
//! committed corpus runs clean. The fuzzing itself runs in `scripts/fuzz.sh` (CI: 30 s a
//! target), not here.

use std::path::Path;
use std::process::Command;

const FUZZ: &str = env!("CARGO_BIN_EXE_grsh-fuzz");

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("grsh-fuzz-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn saved(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir.join("fuzz/crashes"))
        .map(|rd| rd.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    files.sort();
    files
}

#[test]
fn a_panic_that_pcall_swallows_is_a_finding_with_its_input_saved() {
    let dir = scratch("panic");
    let out = Command::new(FUZZ).args(["--seconds", "20", "self-test-panic"]).current_dir(&dir).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("the self-test's deliberate panic"), "stderr: {stderr}");
    let files = saved(&dir);
    let input = files.iter().find(|p| p.extension().is_some_and(|e| e == "txt")).expect("the input is saved");
    assert!(std::fs::read_to_string(input).unwrap().contains("BOOM"));
    // The saved input replays as a finding; a harmless one does not.
    let replay = Command::new(FUZZ).arg("--replay").arg(input).arg("self-test-panic").output().unwrap();
    assert_eq!(replay.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&replay.stdout).contains("FINDING"));
    let harmless = dir.join("harmless.txt");
    std::fs::write(&harmless, "nothing here").unwrap();
    let replay = Command::new(FUZZ).arg("--replay").arg(&harmless).arg("self-test-panic").output().unwrap();
    assert!(replay.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_abort_leaves_the_input_that_caused_it() {
    use std::os::unix::process::ExitStatusExt;
    let dir = scratch("abort");
    let out = Command::new(FUZZ).args(["--seconds", "20", "self-test-abort"]).current_dir(&dir).output().unwrap();
    assert_eq!(out.status.signal(), Some(libc_sigabrt()), "status {:?}", out.status);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("the process aborted; the input it ran is saved as"), "stderr: {stderr}");
    let input = dir.join("fuzz/crashes/self-test-abort-aborted.txt");
    assert!(std::fs::read_to_string(&input).unwrap().contains("BOOM"));
    let _ = std::fs::remove_dir_all(&dir);
}

fn libc_sigabrt() -> i32 {
    6
}

#[test]
fn every_corpus_file_replays_without_a_finding() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let mut count = 0;
    for target in std::fs::read_dir(&corpus).unwrap() {
        let target = target.unwrap().path();
        let name = target.file_name().unwrap().to_str().unwrap().to_string();
        for file in std::fs::read_dir(&target).unwrap() {
            let file = file.unwrap().path();
            let dir = scratch(&format!("replay-{name}"));
            let out = Command::new(FUZZ).arg("--replay").arg(&file).arg(&name).current_dir(&dir).output().unwrap();
            assert!(
                out.status.success(),
                "{} as {name}: {}{}",
                file.display(),
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            count += 1;
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
    assert!(count >= 10, "only {count} corpus files");
}

#[test]
fn an_unknown_target_lists_the_targets() {
    let out = Command::new(FUZZ).args(["--seconds", "1", "nope"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no target `nope`") && stderr.contains("obj, mitsuba, obj-curves, cyhair, usda, lua"),
        "{stderr}"
    );
}

#[test]
fn targets_run_side_by_side_under_one_header_and_an_abort_in_one_still_fails_the_run() {
    let dir = scratch("jobs");
    let out = Command::new(FUZZ)
        .args(["--seconds", "1", "--jobs", "2", "obj", "mitsuba"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stdout.lines().filter(|l| l.starts_with("target")).count(), 1, "{stdout}");
    for name in ["obj ", "mitsuba "] {
        assert_eq!(stdout.lines().filter(|l| l.starts_with(name)).count(), 1, "{name}in {stdout}");
    }

    // One process aborts and the other finds a panic: the run fails, says which process
    // ended how, and both inputs are saved.
    let out = Command::new(FUZZ)
        .args(["--seconds", "20", "--jobs", "2", "self-test-abort", "self-test-panic"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("the process fuzzing self-test-abort ended with"), "stderr: {stderr}");
    assert!(stderr.contains("the process fuzzing self-test-panic ended with"), "stderr: {stderr}");
    assert!(dir.join("fuzz/crashes/self-test-abort-aborted.txt").is_file(), "stderr: {stderr}");
    assert!(saved(&dir).iter().any(|p| p.to_string_lossy().contains("self-test-panic")), "{:?}", saved(&dir));
    let _ = std::fs::remove_dir_all(&dir);
}
