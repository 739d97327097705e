//! Writing output files without clobbering the wrong thing: [`write_atomically`], which
//! every file grsh writes (images, curve exports) goes through.
//!
//! The rules, in the order they are applied:
//!
//! - **Symbolic links are written through.** A link at the path is followed (link after
//!   link, at most 40) to the file it names, and that file is replaced; the link stays a
//!   link pointing at the new contents. This is what a shell's `>` does, and it keeps
//!   setups that link an output name to somewhere else working. A dangling link creates
//!   the file it names. The protection below applies to the file the link reaches.
//! - **Only regular files are replaced.** A directory, a device node such as `/dev/null`,
//!   a FIFO or a socket at the (resolved) path is refused with an error naming the path
//!   and what it is, so a typo or a planted name never replaces a device node (as root)
//!   or blocks on a pipe.
//! - **Read-only files are refused.** A file whose owner may not write it (`chmod u-w`,
//!   `chmod a-w`) is refused, even for root, who could otherwise replace it: the mode says
//!   someone meant it to stay.
//! - **Inputs are protected.** Paths in `protect` (the caller passes the running script
//!   and the assets it loaded) are never replaced. They are compared as files (device
//!   and inode), so another spelling, a hard link or a symbolic link to them is refused
//!   too.
//! - **Temporary file, then rename.** The bytes go to a new file in the target's own
//!   folder (so the rename stays on one file system), named `.NAME.RANDOM.tmp` with 96
//!   random bits from the OS (`/dev/urandom`; where that cannot be read, a
//!   [`RandomState`] hash of the time, the process id and a counter). It is created with
//!   exclusive creation (`O_CREAT | O_EXCL`), so nothing planted at any name, file or
//!   symbolic link, is ever opened or followed. The file is flushed and `fsync`ed before
//!   it is renamed over the target; readers see the old file or the new one, never half,
//!   even after a crash (the folder itself is not synced: see [`write_atomically`]).
//! - **Permissions are kept.** A replaced file's permission bits (without set-user-id,
//!   set-group-id and sticky) go to the new file, and so do its owner and group where the
//!   OS allows it (as root); a new file gets the usual `0o666` less the umask.
//! - **Failures leave things as they were.** Any error (the writer's own included)
//!   removes the temporary file; the old file is untouched.
//! - **Interrupts.** Every temporary file in flight is listed in a process-wide registry;
//!   [`remove_temporaries`] deletes them all. The engine installs no signal handler: a
//!   binary that wants its SIGINT/SIGTERM to leave no `.tmp` behind calls
//!   [`remove_temporaries_before_exit`] from its handler (on a normal thread, as
//!   `ctrlc`-style handlers run, since it takes a lock) and then exits; the `grsh` binary
//!   does this (its `interrupt` module). A write whose temporary was removed fails rather
//!   than renaming.
//! - **Sandbox.** When [`restrict_to_folder`] has been called (`grsh --sandbox`), every
//!   write whose target, after following links, is not inside that folder is refused.
//!
//! Errors are [`EngineError::FileWrite`], whose message says in plain words what is wrong.

use std::ffi::OsStr;
use std::fs::{self, File, Metadata, OpenOptions};
use std::hash::{BuildHasher, Hasher, RandomState};
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

use crate::error::{EngineError, Result};

/// Symbolic links followed from the given path before giving up (as the kernel's `ELOOP`).
const MAX_LINKS: usize = 40;

/// Temporary files being written now, by every thread of the process.
static TEMPORARIES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn registry() -> MutexGuard<'static, Vec<PathBuf>> {
    // A panic while the lock was held leaves a valid list; keep using it.
    TEMPORARIES.lock().unwrap_or_else(|e| e.into_inner())
}

/// Deletes every temporary file that a [`write_atomically`] in this process is writing
/// now, and returns how many it deleted. For a SIGINT/SIGTERM handler to call before the
/// process exits; the writes it interrupts fail instead of renaming.
pub fn remove_temporaries() -> usize {
    remove_temporaries_where(|_| true)
}

fn remove_temporaries_where(pick: impl Fn(&Path) -> bool) -> usize {
    let mut list = registry();
    let mut removed = 0;
    list.retain(|p| {
        if !pick(p) {
            return true;
        }
        if fs::remove_file(p).is_ok() {
            removed += 1;
        }
        false
    });
    removed
}

/// Deletes every temporary file in flight, like [`remove_temporaries`], and then keeps
/// the registry locked for the rest of the process's life, so that no other thread can
/// start a new temporary file between this call and the exit that must follow it. For
/// the signal handler of a binary that exits right after; any write that another thread
/// starts from now on blocks until the process ends.
pub fn remove_temporaries_before_exit() -> usize {
    let mut list = registry();
    let mut removed = 0;
    for p in list.drain(..) {
        if fs::remove_file(&p).is_ok() {
            removed += 1;
        }
    }
    // Leaking the guard is the point: the lock is never released.
    std::mem::forget(list);
    removed
}

/// The only folder writes may go to, once set by [`restrict_to_folder`].
static WRITE_ROOT: Mutex<Option<PathBuf>> = Mutex::new(None);

/// Limits every later [`write_atomically`] in this process to files inside `folder` (or
/// its subfolders), judged after following symbolic links, so that a link in the folder
/// cannot lead a write outside it. For `grsh --sandbox`; it cannot be undone.
pub fn restrict_to_folder(folder: &Path) -> Result<()> {
    let root = fs::canonicalize(folder).map_err(|e| EngineError::FileWrite {
        path: folder.to_path_buf(),
        message: format!("cannot use it as the output folder: {e}"),
    })?;
    *WRITE_ROOT.lock().unwrap_or_else(|e| e.into_inner()) = Some(root);
    Ok(())
}

/// Refuses `target` (link-resolved, in the existing folder `dir`) when writes are
/// restricted to a folder that does not hold it.
fn check_write_root(dir: &Path) -> Result<(), String> {
    let root = WRITE_ROOT.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let Some(root) = root else { return Ok(()) };
    let real = fs::canonicalize(dir).map_err(|e| format!("cannot resolve the folder {}: {e}", dir.display()))?;
    if real.starts_with(&root) {
        Ok(())
    } else {
        Err(format!(
            "it is outside the output folder {} (the sandbox writes only there; the file would go to {})",
            root.display(),
            real.display()
        ))
    }
}

/// Files [`write_atomically`] has written in this process so far.
static WRITTEN: AtomicU64 = AtomicU64::new(0);

/// How many files [`write_atomically`] has written in this process so far (so that a
/// shell can tell "the script wrote nothing" from "it wrote through `image:save`").
pub fn files_written() -> u64 {
    WRITTEN.load(Ordering::Relaxed)
}

/// The temporary files being written now (for diagnostics and tests).
pub fn temporaries() -> Vec<PathBuf> {
    registry().clone()
}

/// Writes a file at `path` through `write`, atomically and under the rules in the
/// [module docs](self): only regular files (or new names) are replaced, symbolic links
/// are written through, read-only files and the paths in `protect` are refused, and a
/// failure (including an error from `write`) leaves any old file byte for byte as it was,
/// with no temporary file behind.
///
/// `write` gets a buffered writer; it need not flush.
pub fn write_atomically(
    path: &Path,
    protect: &[PathBuf],
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<()> {
    let err = |message: String| EngineError::FileWrite { path: path.to_path_buf(), message };
    let target = resolve_links(path).map_err(err)?;
    let name = target.file_name().ok_or_else(|| err("the path names no file".into()))?.to_owned();
    let dir = parent_dir(&target);
    match fs::metadata(&dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => return Err(err(format!("{} is not a folder", dir.display()))),
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Err(err(format!("the folder {} does not exist", dir.display())))
        }
        Err(e) => return Err(err(format!("cannot use the folder {}: {e}", dir.display()))),
    }
    check_write_root(&dir).map_err(err)?;
    let existing = check_target(path, &target, protect).map_err(err)?;

    let (tmp, file) = create_temporary(&dir, &name, random_suffix)
        .map_err(|e| err(format!("cannot create a temporary file in {}: {e}", dir.display())))?;
    let result = fill(&file, existing.as_ref(), write)
        .map_err(|e| e.to_string())
        .and_then(|()| {
            drop(file);
            // Look again just before the rename: what sits at the target now is what the
            // rename replaces.
            check_target(path, &target, protect).map(drop)
        })
        .and_then(|()| commit(&tmp, &target));
    match result {
        // The folder is not synced after the rename: the file's own `fsync` already makes
        // the new bytes durable, so a crash leaves the old file or the new one, whole; the
        // folder's sync would only make the new name survive a power cut sooner, and it
        // cost a whole journal commit (7 ms here, a fifth of rendering nonhier.lua).
        Ok(()) => Ok(()),
        Err(message) => {
            discard(&tmp);
            Err(err(message))
        }
    }
}

/// Follows symbolic links from `path` to the first name that is not one (which may not
/// exist yet).
fn resolve_links(path: &Path) -> Result<PathBuf, String> {
    let mut p = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to =
                    fs::read_link(&p).map_err(|e| format!("cannot read the symbolic link {}: {e}", p.display()))?;
                p = if to.is_absolute() { to } else { parent_dir(&p).join(to) };
            }
            _ => return Ok(p),
        }
    }
    Err(format!("it is a chain of more than {MAX_LINKS} symbolic links"))
}

fn parent_dir(p: &Path) -> PathBuf {
    match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Checks what is at `target` (the link-resolved `path`): nothing, or a writable regular
/// file that is not protected. Returns its metadata when there is one.
fn check_target(path: &Path, target: &Path, protect: &[PathBuf]) -> Result<Option<Metadata>, String> {
    let via = if target == path {
        String::new()
    } else {
        format!("it is a symbolic link to {}, and that ", target.display())
    };
    let it = if via.is_empty() { "it" } else { "" };
    let m = match fs::symlink_metadata(target) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("cannot look at {}: {e}", target.display())),
    };
    if let Some(kind) = not_regular(&m) {
        return Err(format!("{via}{it} is {kind}, not a regular file; grsh replaces only regular files"));
    }
    if read_only(&m) {
        return Err(format!(
            "{via}{it} is read-only (its owner may not write it); make it writable (chmod u+w) or choose another name"
        ));
    }
    let canonical = fs::canonicalize(target).ok();
    for p in protect {
        let same = match fs::metadata(p) {
            Ok(pm) => same_file(&m, &pm) || (canonical.is_some() && fs::canonicalize(p).ok() == canonical),
            Err(_) => false,
        };
        if same {
            let also = if p.as_path() == path { String::new() } else { format!(" ({})", p.display()) };
            return Err(format!(
                "{via}{it} is one of this run's inputs{also} (the script or a file it loaded); choose another name"
            ));
        }
    }
    Ok(Some(m))
}

/// What a non-regular file is, in words; `None` for a regular file.
fn not_regular(m: &Metadata) -> Option<&'static str> {
    let t = m.file_type();
    if t.is_file() {
        return None;
    }
    if t.is_dir() {
        return Some("a directory");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_char_device() {
            return Some("a character device (like /dev/null)");
        }
        if t.is_block_device() {
            return Some("a block device (a disk)");
        }
        if t.is_fifo() {
            return Some("a FIFO (a named pipe)");
        }
        if t.is_socket() {
            return Some("a socket");
        }
    }
    Some("not a regular file")
}

#[cfg(unix)]
fn read_only(m: &Metadata) -> bool {
    use std::os::unix::fs::PermissionsExt;
    m.permissions().mode() & 0o200 == 0
}

#[cfg(not(unix))]
fn read_only(m: &Metadata) -> bool {
    m.permissions().readonly()
}

#[cfg(unix)]
fn same_file(a: &Metadata, b: &Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
fn same_file(_: &Metadata, _: &Metadata) -> bool {
    false
}

/// Creates `dir/.NAME.SUFFIX.tmp` exclusively, trying fresh suffixes while a name is
/// taken, and registers it (under the registry's lock, so [`remove_temporaries`] never
/// misses a file that exists).
fn create_temporary(dir: &Path, name: &OsStr, mut suffix: impl FnMut() -> String) -> io::Result<(PathBuf, File)> {
    // Keep the temporary's name within NAME_MAX (255 bytes) for long target names.
    let mut stem: String = name.to_string_lossy().into_owned();
    if stem.len() > 200 {
        let mut cut = 200;
        while !stem.is_char_boundary(cut) {
            cut -= 1;
        }
        stem.truncate(cut);
    }
    for _ in 0..16 {
        let tmp = dir.join(format!(".{stem}.{}.tmp", suffix()));
        let mut list = registry();
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => {
                list.push(tmp.clone());
                return Ok((tmp, f));
            }
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(io::Error::new(io::ErrorKind::AlreadyExists, "every temporary name tried was taken"))
}

/// Writes the contents and the old file's permissions into the temporary, and syncs it.
fn fill(
    file: &File,
    existing: Option<&Metadata>,
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> io::Result<()> {
    if let Some(m) = existing {
        keep_permissions(file, m)?;
    }
    let mut out = BufWriter::with_capacity(1 << 16, file);
    write(&mut out)?;
    out.flush()?;
    drop(out);
    file.sync_all()
}

#[cfg(unix)]
fn keep_permissions(file: &File, old: &Metadata) -> io::Result<()> {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let mine = file.metadata()?;
    if (mine.uid(), mine.gid()) != (old.uid(), old.gid()) {
        // Only root may give a file away; elsewhere the new file is the writer's.
        let _ = std::os::unix::fs::fchown(file, Some(old.uid()), Some(old.gid()));
    }
    file.set_permissions(fs::Permissions::from_mode(old.permissions().mode() & 0o777))
}

#[cfg(not(unix))]
fn keep_permissions(file: &File, old: &Metadata) -> io::Result<()> {
    file.set_permissions(old.permissions())
}

/// Renames the temporary over the target and forgets it, under the registry's lock: a
/// concurrent [`remove_temporaries`] either ran before (and the rename fails) or finds
/// nothing left to remove.
fn commit(tmp: &Path, target: &Path) -> Result<(), String> {
    let mut list = registry();
    let Some(i) = list.iter().position(|p| p == tmp) else {
        return Err("the write was interrupted (its temporary file was removed)".into());
    };
    fs::rename(tmp, target).map_err(|e| e.to_string())?;
    list.swap_remove(i);
    WRITTEN.fetch_add(1, Ordering::Relaxed);
    Ok(())
}

/// Removes a temporary after a failure and forgets it.
fn discard(tmp: &Path) {
    let mut list = registry();
    let _ = fs::remove_file(tmp);
    list.retain(|p| p != tmp);
}

/// 96 random bits as 24 hex digits.
fn random_suffix() -> String {
    let mut bytes = [0u8; 12];
    if File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut bytes)).is_err() {
        // RandomState's keys come from the OS once per thread; mixing in the time, the
        // process id and a counter keeps each call's hash fresh.
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        for (k, chunk) in bytes.chunks_mut(8).enumerate() {
            let mut h = RandomState::new().build_hasher();
            h.write_u64(k as u64);
            h.write_u64(n);
            h.write_u32(std::process::id());
            h.write_u128(nanos);
            let v = h.finish().to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
    }
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scratch folder, removed when dropped.
    struct Scratch(PathBuf);

    impl Scratch {
        fn new(tag: &str) -> Scratch {
            let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
            let d = std::env::temp_dir().join(format!("grsh-output-{tag}-{}-{nanos}", std::process::id()));
            fs::create_dir_all(&d).unwrap();
            Scratch(d)
        }
        fn path(&self, name: &str) -> PathBuf {
            self.0.join(name)
        }
        fn names(&self) -> Vec<String> {
            let mut v: Vec<String> =
                fs::read_dir(&self.0).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
            v.sort();
            v
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    fn put(path: &Path, text: &'static str) -> Result<()> {
        write_atomically(path, &[], |w| w.write_all(text.as_bytes()))
    }

    #[test]
    fn writes_new_files_and_replaces_old_ones() {
        let s = Scratch::new("basic");
        let p = s.path("a.txt");
        put(&p, "one").unwrap();
        assert_eq!(fs::read_to_string(&p).unwrap(), "one");
        put(&p, "two").unwrap();
        assert_eq!(fs::read_to_string(&p).unwrap(), "two");
        assert_eq!(s.names(), ["a.txt"]);
    }

    #[test]
    fn a_missing_folder_is_named() {
        let e = put(Path::new("/nonexistent-grsh-dir/x.txt"), "x").unwrap_err();
        assert!(matches!(e, EngineError::FileWrite { .. }), "{e:?}");
        assert!(e.to_string().contains("the folder /nonexistent-grsh-dir does not exist"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let s = Scratch::new("fifo");
        let p = s.path("pipe.png");
        let ok = std::process::Command::new("mkfifo").arg(&p).status().map(|st| st.success()).unwrap_or(false);
        if !ok {
            eprintln!("skipped: mkfifo is not available");
            return;
        }
        let e = put(&p, "x").unwrap_err().to_string();
        assert!(e.contains(&p.display().to_string()) && e.contains("FIFO"), "{e}");
        use std::os::unix::fs::FileTypeExt;
        assert!(fs::symlink_metadata(&p).unwrap().file_type().is_fifo(), "the FIFO was replaced");
        assert_eq!(s.names(), ["pipe.png"], "a temporary was left");
    }

    #[test]
    fn a_directory_is_refused() {
        let s = Scratch::new("dir");
        let p = s.path("out.png");
        fs::create_dir(&p).unwrap();
        let e = put(&p, "x").unwrap_err().to_string();
        assert!(e.contains("out.png") && e.contains("is a directory"), "{e}");
        assert!(p.is_dir());
        assert_eq!(s.names(), ["out.png"]);
    }

    #[cfg(unix)]
    #[test]
    fn dev_null_is_refused_as_root() {
        use std::os::unix::fs::MetadataExt;
        // Root could replace /dev/null by renaming over it; others cannot even try, so
        // the check that matters is root's. Whether we are root: who owns what we create.
        let s = Scratch::new("root");
        fs::write(s.path("probe"), "").unwrap();
        if fs::metadata(s.path("probe")).unwrap().uid() != 0 {
            eprintln!("skipped: not running as root, so /dev/null could not be replaced anyway");
            return;
        }
        let before = fs::metadata("/dev/null").unwrap();
        let e = put(Path::new("/dev/null"), "x").unwrap_err().to_string();
        assert!(e.contains("/dev/null") && e.contains("character device"), "{e}");
        let after = fs::metadata("/dev/null").unwrap();
        assert!(same_file(&before, &after) && after.file_type() == before.file_type());
        // A link to it is refused as well, and says where it leads.
        let link = s.path("out.png");
        std::os::unix::fs::symlink("/dev/null", &link).unwrap();
        let e = put(&link, "x").unwrap_err().to_string();
        assert!(e.contains("symbolic link to /dev/null") && e.contains("character device"), "{e}");
    }

    #[test]
    fn protected_paths_are_refused_under_any_name() {
        let s = Scratch::new("protect");
        let script = s.path("scene.lua");
        fs::write(&script, "-- the script").unwrap();
        let protect = [script.clone()];
        let e = write_atomically(&script, &protect, |w| w.write_all(b"x")).unwrap_err().to_string();
        assert!(e.contains("scene.lua") && e.contains("one of this run's inputs"), "{e}");
        // Another spelling of the same file.
        let other = s.0.join(".").join("scene.lua");
        assert!(write_atomically(&other, &protect, |w| w.write_all(b"x")).is_err());
        #[cfg(unix)]
        {
            let link = s.path("out.png");
            std::os::unix::fs::symlink("scene.lua", &link).unwrap();
            let e = write_atomically(&link, &protect, |w| w.write_all(b"x")).unwrap_err().to_string();
            assert!(e.contains("one of this run's inputs"), "{e}");
            fs::hard_link(&script, s.path("hard.lua")).unwrap();
            assert!(write_atomically(&s.path("hard.lua"), &protect, |w| w.write_all(b"x")).is_err());
        }
        assert_eq!(fs::read_to_string(&script).unwrap(), "-- the script");
        // Unprotected neighbours are fine.
        write_atomically(&s.path("fine.png"), &protect, |w| w.write_all(b"x")).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_symlink_is_written_through_and_stays_a_link() {
        let s = Scratch::new("link");
        fs::create_dir(s.path("real")).unwrap();
        fs::write(s.path("real/out.png"), "old").unwrap();
        let link = s.path("out.png");
        std::os::unix::fs::symlink("real/out.png", &link).unwrap();
        put(&link, "new").unwrap();
        assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(fs::read_link(&link).unwrap(), Path::new("real/out.png"));
        assert_eq!(fs::read_to_string(s.path("real/out.png")).unwrap(), "new");
        assert_eq!(s.names(), ["out.png", "real"]);
        assert_eq!(fs::read_dir(s.path("real")).unwrap().count(), 1, "a temporary was left beside the target");
        // A dangling link creates the file it names.
        let dangling = s.path("later.png");
        std::os::unix::fs::symlink("real/later.png", &dangling).unwrap();
        put(&dangling, "made").unwrap();
        assert_eq!(fs::read_to_string(s.path("real/later.png")).unwrap(), "made");
        assert!(fs::symlink_metadata(&dangling).unwrap().file_type().is_symlink());
        // A loop of links is an error, not a hang.
        std::os::unix::fs::symlink("loop-b", s.path("loop-a")).unwrap();
        std::os::unix::fs::symlink("loop-a", s.path("loop-b")).unwrap();
        let e = put(&s.path("loop-a"), "x").unwrap_err().to_string();
        assert!(e.contains("symbolic links"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn permissions_are_kept_and_read_only_files_refused() {
        use std::os::unix::fs::PermissionsExt;
        let s = Scratch::new("perm");
        let p = s.path("out.png");
        fs::write(&p, "old").unwrap();
        fs::set_permissions(&p, fs::Permissions::from_mode(0o640)).unwrap();
        put(&p, "new").unwrap();
        assert_eq!(fs::metadata(&p).unwrap().permissions().mode() & 0o7777, 0o640);
        assert_eq!(fs::read_to_string(&p).unwrap(), "new");

        fs::set_permissions(&p, fs::Permissions::from_mode(0o444)).unwrap();
        let e = put(&p, "newer").unwrap_err().to_string();
        assert!(e.contains("out.png") && e.contains("read-only"), "{e}");
        assert_eq!(fs::read_to_string(&p).unwrap(), "new");
        assert_eq!(s.names(), ["out.png"]);
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let s = Scratch::new("fail");
        let p = s.path("out.png");
        let old: Vec<u8> = (0..=255).collect();
        fs::write(&p, &old).unwrap();
        let e = write_atomically(&p, &[], |w| {
            w.write_all(b"half a file")?;
            Err(io::Error::other("the encoder gave up"))
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("the encoder gave up"), "{e}");
        assert_eq!(fs::read(&p).unwrap(), old);
        assert_eq!(s.names(), ["out.png"]);
        assert!(!temporaries().iter().any(|t| t.starts_with(&s.0)));
    }

    #[test]
    fn temporary_names_are_fresh_and_registered_while_writing() {
        let s = Scratch::new("names");
        let p = s.path("out.png");
        let mut seen = Vec::new();
        for _ in 0..2 {
            write_atomically(&p, &[], |w| {
                let mine: Vec<PathBuf> = temporaries().into_iter().filter(|t| t.starts_with(&s.0)).collect();
                assert_eq!(mine.len(), 1, "{mine:?}");
                assert!(mine[0].exists());
                seen.push(mine[0].clone());
                w.write_all(b"x")
            })
            .unwrap();
        }
        assert_ne!(seen[0], seen[1], "two writes used the same temporary name");
        for t in &seen {
            let n = t.file_name().unwrap().to_string_lossy().into_owned();
            assert!(n.starts_with(".out.png.") && n.ends_with(".tmp") && n.len() == ".out.png.".len() + 24 + 4, "{n}");
        }
        assert_eq!(s.names(), ["out.png"]);
    }

    #[cfg(unix)]
    #[test]
    fn a_planted_symlink_at_a_temporary_name_is_not_followed() {
        let s = Scratch::new("plant");
        let victim = s.path("victim.txt");
        fs::write(&victim, "precious").unwrap();
        // The old predictable names, and the name the next suffix will produce.
        for n in [format!(".out.png.{}.tmp", std::process::id()), ".out.png.planted.tmp".into()] {
            std::os::unix::fs::symlink(&victim, s.path(&n)).unwrap();
        }
        let mut suffixes = ["planted".to_string(), "fresh".to_string()].into_iter();
        let (tmp, mut f) = create_temporary(&s.0, OsStr::new("out.png"), || suffixes.next().unwrap()).unwrap();
        assert_eq!(tmp, s.path(".out.png.fresh.tmp"));
        f.write_all(b"mine").unwrap();
        drop(f);
        discard(&tmp);
        put(&s.path("out.png"), "image").unwrap();
        assert_eq!(fs::read_to_string(&victim).unwrap(), "precious");
        assert_eq!(fs::read_to_string(s.path("out.png")).unwrap(), "image");
        assert!(fs::symlink_metadata(s.path(".out.png.planted.tmp")).unwrap().file_type().is_symlink());
    }

    #[test]
    fn remove_temporaries_deletes_in_flight_files_and_the_write_fails() {
        let s = Scratch::new("signal");
        let p = s.path("out.png");
        fs::write(&p, "old").unwrap();
        let e = write_atomically(&p, &[], |w| {
            w.write_all(b"partial")?;
            // What a SIGINT handler does, mid-write (limited to this test's folder, as
            // other tests write in parallel in this process).
            assert_eq!(remove_temporaries_where(|t| t.starts_with(&s.0)), 1);
            Ok(())
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("interrupted") || e.contains("No such file"), "{e}");
        assert_eq!(fs::read_to_string(&p).unwrap(), "old");
        assert_eq!(s.names(), ["out.png"]);
    }
}
