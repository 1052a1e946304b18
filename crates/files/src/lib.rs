//! How graspgraph writes files, so that an interruption at any instant (Ctrl-C, SIGTERM,
//! `kill -9`, a full disk) leaves every file whole or absent.
//!
//! - [`write_atomically`] replaces a whole file: the bytes go to a temporary file that is renamed
//!   over the target, so a reader sees the old file or the new one, never part of one; on a
//!   failure the temporary is removed. On Linux the temporary has no name until it is complete
//!   (`O_TMPFILE`, then `linkat`), so even a process killed mid-write leaves no partial file.
//! - [`AppendFile`] appends JSON Lines: one write call per line, so a line is whole or missing
//!   (a torn line can only be the last, cut by a full disk or a kill inside that call); opening
//!   drops a torn last line so the next line starts clean, and says so.
//! - [`read_lines`] reads such a file back: every whole line, and the torn last line, if any,
//!   reported rather than fatal.
//!
//! Durability against a power cut is not the aim here: whole files are not synced (the scene
//! graph's journal syncs each line itself).
//!
//! ```
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("report.json");
//! graspgraph_files::write_atomically(&path, b"{}\n")?;
//! assert_eq!(std::fs::read(&path)?, b"{}\n");
//! # Ok::<(), std::io::Error>(())
//! ```

use std::fs::{File, OpenOptions};
use std::io::{self, Read as _, Seek as _, SeekFrom, Write as _};
use std::path::{Path, PathBuf};

/// The suffix of the temporary a whole-file write renames over its target.
pub const TEMPORARY_SUFFIX: &str = ".tmp";

/// The temporary beside `path` that [`write_atomically`] uses: `report.json` →
/// `report.json.tmp`.
pub fn temporary_for(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(TEMPORARY_SUFFIX);
    PathBuf::from(name)
}

/// Writes `bytes` as the whole of `path`, atomically: a crash, a kill or a full disk leaves the
/// old file or the new one, never half of one, and no temporary behind after a failure.
///
/// # Errors
/// The I/O error of writing or renaming; the target is then as it was.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let temporary = temporary_for(path);
    let result =
        write_temporary(path, &temporary, bytes).and_then(|()| std::fs::rename(&temporary, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    result
}

/// Writes `bytes` to `temporary` so that the name appears only with the whole content where the
/// system allows it.
fn write_temporary(path: &Path, temporary: &Path, bytes: &[u8]) -> io::Result<()> {
    #[cfg(target_os = "linux")]
    if let Some(done) = linux::write_unnamed_then_name(path, temporary, bytes) {
        return done;
    }
    let _ = path;
    std::fs::write(temporary, bytes)
}

#[cfg(target_os = "linux")]
mod linux {
    use super::*;
    use rustix::fs::{AtFlags, CWD, Mode, OFlags};
    use std::os::fd::AsRawFd as _;

    /// Writes into an unnamed file in `path`'s folder and links it as `temporary` when complete;
    /// `None` where the file system or the system lacks `O_TMPFILE` or `/proc` (the caller
    /// writes `temporary` directly then).
    pub(super) fn write_unnamed_then_name(
        path: &Path,
        temporary: &Path,
        bytes: &[u8],
    ) -> Option<io::Result<()>> {
        let folder = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let fd = rustix::fs::open(
            folder,
            OFlags::WRONLY | OFlags::TMPFILE | OFlags::CLOEXEC,
            Mode::from_raw_mode(0o644),
        )
        .ok()?;
        let mut file = File::from(fd);
        if let Err(e) = file.write_all(bytes) {
            return Some(Err(e));
        }
        // A stale temporary of a killed write would make linkat fail.
        let _ = std::fs::remove_file(temporary);
        let unnamed = format!("/proc/self/fd/{}", file.as_raw_fd());
        rustix::fs::linkat(
            CWD,
            unnamed.as_str(),
            CWD,
            temporary,
            AtFlags::SYMLINK_FOLLOW,
        )
        .ok()
        .map(|()| Ok(()))
    }
}

/// A line cut off at the end of a JSON Lines file (by a full disk, or a kill inside its write).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TornLine {
    /// Its line number, from 1.
    pub line: usize,
    /// How many bytes of it were written.
    pub bytes: usize,
}

impl std::fmt::Display for TornLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "line {} was cut off after {} bytes (an interrupted write)",
            self.line, self.bytes
        )
    }
}

/// The whole lines of a JSON Lines file, numbered from 1, and its torn last line if any.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Lines {
    /// `(line number, text without the newline)`, blank lines left out.
    pub lines: Vec<(usize, String)>,
    /// The last line, when it has no newline: it was never completely written.
    pub torn: Option<TornLine>,
}

/// Splits file content into whole lines and a torn tail.
fn split_lines(bytes: &[u8]) -> io::Result<Lines> {
    let whole_end = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
    let (whole, tail) = bytes.split_at(whole_end);
    let text = std::str::from_utf8(whole).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("not UTF-8 (byte {})", e.valid_up_to()),
        )
    })?;
    let lines: Vec<(usize, String)> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i + 1, l.to_owned()))
        .collect();
    let torn = (!tail.is_empty()).then(|| TornLine {
        line: text.lines().count() + 1,
        bytes: tail.len(),
    });
    Ok(Lines { lines, torn })
}

/// Reads a JSON Lines file written by [`AppendFile`]: its whole lines, and the torn last line
/// (not returned, reported in [`Lines::torn`]).
///
/// # Errors
/// The I/O error of reading, or `InvalidData` when the whole lines are not UTF-8.
pub fn read_lines(path: &Path) -> io::Result<Lines> {
    split_lines(&std::fs::read(path)?)
}

/// A JSON Lines file opened for appending whole lines.
#[derive(Debug)]
pub struct AppendFile {
    file: File,
}

impl AppendFile {
    /// Opens `path` for appending, creating it (not its folder) when missing. A torn last line
    /// is cut off, so that the next line starts at a line's beginning; it is returned.
    ///
    /// # Errors
    /// The I/O error of opening, reading or truncating the file.
    pub fn open(path: &Path) -> io::Result<(Self, Option<TornLine>)> {
        let mut file = OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(path)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)?;
        let torn = split_lines(&bytes).map_or(None, |lines| lines.torn);
        if let Some(torn) = torn {
            let keep = bytes.len() - torn.bytes;
            file.set_len(keep as u64)?;
            file.seek(SeekFrom::End(0))?;
        }
        Ok((Self { file }, torn))
    }

    /// Creates `path` empty (replacing it) for appending.
    ///
    /// # Errors
    /// The I/O error of creating the file.
    pub fn create(path: &Path) -> io::Result<Self> {
        let file = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(path)?;
        Ok(Self { file })
    }

    /// Appends `line` and a newline in one write call (a line is whole or, cut by a full disk or
    /// a kill inside the call, torn at the end of the file), and flushes it to the system.
    ///
    /// # Errors
    /// `InvalidInput` when `line` holds a newline (it would be two lines); the I/O error of
    /// writing.
    pub fn append_line(&mut self, line: &str) -> io::Result<()> {
        if line.contains('\n') {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "a JSON Lines entry must not contain a newline",
            ));
        }
        let mut bytes = Vec::with_capacity(line.len() + 1);
        bytes.extend_from_slice(line.as_bytes());
        bytes.push(b'\n');
        self.file.write_all(&bytes)?;
        self.file.flush()
    }

    /// Syncs the appended data to the disk (the journal does after each entry).
    ///
    /// # Errors
    /// The I/O error of syncing.
    pub fn sync_data(&self) -> io::Result<()> {
        self.file.sync_data()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_atomic_write_replaces_the_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("graph.json");
        write_atomically(&path, b"old").expect("write");
        write_atomically(&path, b"new").expect("write");
        assert_eq!(std::fs::read(&path).expect("read"), b"new");
        assert!(!temporary_for(&path).exists());
        // A stale temporary from a killed write does not stop the next one.
        std::fs::write(temporary_for(&path), b"half").expect("write");
        write_atomically(&path, b"newer").expect("write");
        assert_eq!(std::fs::read(&path).expect("read"), b"newer");
        assert!(!temporary_for(&path).exists());
    }

    #[test]
    fn a_failed_atomic_write_keeps_the_old_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("report.json");
        write_atomically(&path, b"old").expect("write");
        // Something that is not ours where the temporary would go makes the write fail.
        std::fs::create_dir(temporary_for(&path)).expect("folder");
        assert!(write_atomically(&path, b"new").is_err());
        assert_eq!(std::fs::read(&path).expect("read"), b"old");
        // A folder that does not exist: nothing is left behind.
        let missing = dir.path().join("missing/x.json");
        assert!(write_atomically(&missing, b"x").is_err());
        assert!(!temporary_for(&missing).exists());
    }

    #[test]
    fn a_torn_last_line_is_reported_on_reading_and_cut_off_on_opening() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("log.jsonl");
        std::fs::write(&path, "{\"a\":1}\n\n{\"b\":2}\n{\"c\":").expect("write");
        let lines = read_lines(&path).expect("read");
        assert_eq!(
            lines.lines,
            vec![(1, "{\"a\":1}".to_owned()), (3, "{\"b\":2}".to_owned())]
        );
        assert_eq!(lines.torn, Some(TornLine { line: 4, bytes: 5 }));
        let (mut file, torn) = AppendFile::open(&path).expect("open");
        assert_eq!(torn, Some(TornLine { line: 4, bytes: 5 }));
        file.append_line("{\"d\":4}").expect("append");
        let lines = read_lines(&path).expect("read");
        assert_eq!(lines.torn, None);
        assert_eq!(lines.lines.last(), Some(&(4, "{\"d\":4}".to_owned())));
    }

    #[test]
    fn a_line_with_a_newline_is_refused() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let mut file = AppendFile::create(&dir.path().join("log.jsonl")).expect("create");
        assert!(file.append_line("a\nb").is_err());
    }
}
