//! Atomic, durable file writes: a temporary file in the target's directory, fsynced, renamed
//! over the target, then the directory fsynced. A reader sees the old file or the new one,
//! never a torn one, even across a crash.
//!
//! A target that is not a regular file (`/dev/null`, a FIFO) is written in place: a rename
//! would replace the device node itself. So is one of the process's own descriptors
//! (`/dev/stdout`, `/dev/fd/N`, `/proc/self/fd/N`), appended to: behind it is whatever the
//! shell opened (a pipe, or a file opened to append with `>>`, which a rename would replace).
//! A symbolic link is followed, a dangling one too, so the link stays and the file it names is
//! replaced (or created).

use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// How the temporary files of a write begin (hidden; a crash mid-write may leave one).
pub const TMP_PREFIX: &str = ".gonio-tmp-";

/// Writes `bytes` to `path` atomically.
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// Writes `bytes` to `path` atomically for readers (temp file + rename) but without fsync:
/// for frequently rewritten files whose loss in a power cut is harmless (they are rebuilt).
pub fn write_fast(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = AtomicFile::create_fast(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// A file written as a stream and replaced atomically: what is written goes to a temporary
/// file in the target's directory; [`AtomicFile::commit`] fsyncs it, renames it over the
/// target and fsyncs the directory, as [`write`] does. Dropped without a commit (an error on
/// the way), the temporary file is removed and the target is untouched.
///
/// For outputs too large to build in memory first: the caller writes each part as soon as it
/// is ready. Writes go straight to the file (no buffer): write large pieces, or wrap it in a
/// [`std::io::BufWriter`].
#[derive(Debug)]
pub struct AtomicFile {
    inner: Inner,
    durable: bool,
    /// Bytes written so far.
    written: u64,
    /// Bytes whose writeback has been started ([`AtomicFile::start_writeback`]).
    started: u64,
}

/// A durable write starts the disk writing every this many bytes, rather than leaving all of
/// them to the fsync of [`AtomicFile::commit`].
const WRITEBACK: u64 = 2 << 20;

#[derive(Debug)]
enum Inner {
    /// A temporary file, renamed over `target` (in `dir`) on commit.
    Temp {
        tmp: tempfile::NamedTempFile,
        target: PathBuf,
        dir: PathBuf,
    },
    /// A target that is not a regular file, written in place.
    InPlace(std::fs::File),
}

impl AtomicFile {
    /// Starts a durable atomic write of `path` (fsynced on [`AtomicFile::commit`]).
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Self::open(path, true)
    }

    /// Starts an atomic write of `path` that is not fsynced (see [`write_fast`]).
    pub fn create_fast(path: &Path) -> std::io::Result<Self> {
        Self::open(path, false)
    }

    /// A write in place into the already open `f`.
    fn in_place(f: std::fs::File, durable: bool) -> Self {
        Self {
            inner: Inner::InPlace(f),
            durable,
            written: 0,
            started: 0,
        }
    }

    fn open(path: &Path, durable: bool) -> std::io::Result<Self> {
        if is_own_descriptor(path) {
            let f = std::fs::OpenOptions::new().append(true).open(path)?;
            return Ok(Self::in_place(f, durable));
        }
        let resolved = resolve(path);
        let path = resolved.as_path();
        if let Ok(m) = std::fs::metadata(path) {
            if !m.is_file() && !m.is_dir() {
                let f = std::fs::OpenOptions::new().write(true).open(path)?;
                return Ok(Self::in_place(f, durable));
            }
        }
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        // A temporary file is private (0600) by default; the result is a normal output file,
        // so it gets the mode any new file gets here (0666 less the umask), readable by the
        // lab's tools.
        // The temporary file's name means nothing to the user: an error names the target.
        let tmp = tempfile::Builder::new()
            .prefix(TMP_PREFIX)
            .permissions(std::fs::Permissions::from_mode(0o666))
            .tempfile_in(dir)
            .map_err(|e| {
                let why = if dir.is_dir() {
                    std::io::Error::from(e.kind()).to_string()
                } else {
                    format!("the directory {} does not exist", dir.display())
                };
                std::io::Error::new(e.kind(), why)
            })?;
        Ok(Self {
            inner: Inner::Temp {
                tmp,
                target: path.to_path_buf(),
                dir: dir.to_path_buf(),
            },
            durable,
            written: 0,
            started: 0,
        })
    }

    /// Ends the write: the file's data fsynced (durable writes), renamed over the target,
    /// the directory fsynced. A target that is not a regular file is only flushed.
    pub fn commit(self) -> std::io::Result<()> {
        match self.inner {
            Inner::InPlace(mut f) => f.flush(),
            Inner::Temp { tmp, target, dir } => {
                if self.durable {
                    tmp.as_file().sync_all()?;
                }
                tmp.persist(&target).map_err(|e| e.error)?;
                if self.durable {
                    sync_dir(&dir)?;
                }
                Ok(())
            }
        }
    }

    /// Asks the kernel to start writing what was written since the last call to the disk
    /// (`sync_file_range(SYNC_FILE_RANGE_WRITE)`: it returns once the writes are queued),
    /// so that the fsync of [`AtomicFile::commit`] waits for the last few MB only, not for
    /// the whole file: the disk writes while the rest of the file is being formatted. A
    /// hint, on Linux only; the fsync is what makes the file durable.
    fn start_writeback(&mut self) {
        #[cfg(target_os = "linux")]
        if let Inner::Temp { tmp, .. } = &self.inner {
            use std::os::fd::AsRawFd;
            let (from, len) = (self.started, self.written - self.started);
            // SAFETY: a plain system call on a file descriptor this struct owns; it reads
            // no memory of ours. Its result is ignored: a failure only leaves the writing to
            // the fsync.
            unsafe {
                libc::sync_file_range(
                    tmp.as_file().as_raw_fd(),
                    from as libc::off64_t,
                    len as libc::off64_t,
                    libc::SYNC_FILE_RANGE_WRITE,
                );
            }
        }
        self.started = self.written;
    }

    /// Counts `n` bytes written; starts their writeback every [`WRITEBACK`] bytes of a
    /// durable write.
    fn wrote(&mut self, n: usize) {
        self.written += n as u64;
        if self.durable && self.written - self.started >= WRITEBACK {
            self.start_writeback();
        }
    }

    fn file(&mut self) -> &mut std::fs::File {
        match &mut self.inner {
            Inner::Temp { tmp, .. } => tmp.as_file_mut(),
            Inner::InPlace(f) => f,
        }
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file().write(buf)?;
        self.wrote(n);
        Ok(n)
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.file().write_all(buf)?;
        self.wrote(buf.len());
        Ok(())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file().flush()
    }
}

/// The file a write is about to replace, kept alive under a second, hidden name in its
/// directory ([`hold`]) so that the replacement only drops a name: the old file's deletion
/// happens when this is dropped, which the caller can do on another thread while it goes on.
///
/// Deleting a large file is not free: on this project's test machines (ext4 mounted with
/// `discard`) the rename over a 17.6 MB file took 9 ms, and an unlink of such a file 12 ms of
/// wall time for 1 ms of CPU — a wait the process can spend computing instead. Readers see
/// nothing of it (the target is the old file, then the new one, as before); a crash before
/// the drop leaves the hidden name ([`TMP_PREFIX`]) behind, as a crash mid-write leaves a
/// temporary file.
#[derive(Debug)]
pub struct Held {
    /// The hidden name; removed on drop.
    _name: tempfile::TempPath,
}

/// Holds the regular file at `path` (following a symbolic link, as [`write`] does) before it
/// is replaced: a hard link to it under a hidden name in the same directory. `None` when there
/// is no regular file there or the file system refuses the link; the replacement then deletes
/// the old file itself, as it always did.
pub fn hold(path: &Path) -> Option<Held> {
    if is_own_descriptor(path) {
        return None;
    }
    let path = std::fs::canonicalize(path).ok()?;
    if !std::fs::metadata(&path).ok()?.is_file() {
        return None;
    }
    // A random free name (retried if taken), removed when the `TempPath` is dropped.
    let name = tempfile::Builder::new()
        .prefix(TMP_PREFIX)
        .make_in(path.parent()?, |name| std::fs::hard_link(&path, name))
        .ok()?
        .into_temp_path();
    Some(Held { _name: name })
}

/// Whether `path` names one of this process's open file descriptors (see the module's comment).
fn is_own_descriptor(path: &Path) -> bool {
    let s = path.as_os_str().to_string_lossy();
    s == "/dev/stdout"
        || s == "/dev/stderr"
        || s.starts_with("/dev/fd/")
        || s.starts_with("/proc/self/fd/")
}

/// `path` with its symbolic links followed, the last one even when it dangles (the file a
/// write there creates); `path` itself when it is no link. At most 40 links, as the kernel.
pub fn resolve(path: &Path) -> PathBuf {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => match std::fs::read_link(&p) {
                Ok(t) if t.is_absolute() => p = t,
                Ok(t) => p = p.parent().unwrap_or(Path::new(".")).join(t),
                Err(_) => break,
            },
            _ => break,
        }
    }
    p
}

/// Fsyncs a directory so that a rename or a new entry in it survives a crash.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn replaces_content() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        super::write(&p, b"one").unwrap();
        super::write(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
        // The same mode as any file created here (not the temporary file's private 0600).
        let plain = d.path().join("plain.txt");
        std::fs::write(&plain, b"x").unwrap();
        let mode = |p: &std::path::Path| p.metadata().unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&p), mode(&plain));
    }

    /// One of the process's own descriptors (`/dev/stdout` behind `>> file`) is appended to,
    /// never renamed over: the file the shell opened keeps its earlier contents and its inode.
    /// A dangling link gets its file created behind it.
    #[test]
    fn own_descriptors_are_appended_to_and_dangling_links_followed() {
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::MetadataExt;
        let d = tempfile::tempdir().unwrap();
        let log = d.path().join("log.txt");
        std::fs::write(&log, b"earlier\n").unwrap();
        let inode = std::fs::metadata(&log).unwrap().ino();
        let opened = std::fs::OpenOptions::new().append(true).open(&log).unwrap();
        let fd = std::path::PathBuf::from(format!("/proc/self/fd/{}", opened.as_raw_fd()));
        super::write(&fd, b"appended\n").unwrap();
        assert!(super::hold(&fd).is_none());
        drop(opened);
        assert_eq!(std::fs::read(&log).unwrap(), b"earlier\nappended\n");
        assert_eq!(std::fs::metadata(&log).unwrap().ino(), inode);
        let link = d.path().join("dangling");
        std::os::unix::fs::symlink("made.txt", &link).unwrap();
        super::write(&link, b"made").unwrap();
        assert!(link.symlink_metadata().unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read(d.path().join("made.txt")).unwrap(), b"made");
        assert_eq!(super::resolve(&link), d.path().join("made.txt"));
    }

    /// A FIFO (like /dev/null, not a regular file) is written in place, not replaced by a
    /// regular file; a symbolic link stays a link to the new content.
    #[test]
    fn special_files_and_links_are_kept() {
        use std::os::unix::fs::FileTypeExt;
        let d = tempfile::tempdir().unwrap();
        let fifo = d.path().join("fifo");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        let reader = {
            let f = fifo.clone();
            std::thread::spawn(move || std::fs::read(f).unwrap())
        };
        super::write(&fifo, b"through the pipe").unwrap();
        assert_eq!(reader.join().unwrap(), b"through the pipe");
        assert!(fifo.metadata().unwrap().file_type().is_fifo());
        let target = d.path().join("target.txt");
        std::fs::write(&target, b"old").unwrap();
        let link = d.path().join("link.txt");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        super::write(&link, b"new").unwrap();
        assert!(link.symlink_metadata().unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
    }

    /// A streamed write replaces the target only on commit; dropped half-written, it leaves
    /// the old file and no temporary file behind.
    #[test]
    fn streamed_write_is_all_or_nothing() {
        use std::io::Write;
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        super::write(&p, b"old").unwrap();
        let mut f = super::AtomicFile::create(&p).unwrap();
        f.write_all(b"half of the ").unwrap();
        drop(f);
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
        let mut f = super::AtomicFile::create(&p).unwrap();
        f.write_all(b"new ").unwrap();
        // Not visible before the commit.
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        f.write_all(b"content").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new content");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    /// A held file outlives its replacement until the hold is dropped; then nothing is left
    /// but the new file.
    #[test]
    fn a_held_file_goes_when_the_hold_is_dropped() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        assert!(super::hold(&p).is_none(), "nothing to hold yet");
        super::write(&p, b"old").unwrap();
        let held = super::hold(&p).expect("a regular file");
        super::write(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        let names = || std::fs::read_dir(d.path()).unwrap().count();
        assert_eq!(names(), 2);
        drop(held);
        assert_eq!(names(), 1);
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        // Through a link, the file it names is held.
        let link = d.path().join("link.txt");
        std::os::unix::fs::symlink(&p, &link).unwrap();
        let held = super::hold(&link).unwrap();
        super::write(&link, b"newer").unwrap();
        drop(held);
        assert_eq!(std::fs::read(&p).unwrap(), b"newer");
        assert_eq!(names(), 2);
        assert!(super::hold(d.path()).is_none(), "a directory is not held");
    }
}
