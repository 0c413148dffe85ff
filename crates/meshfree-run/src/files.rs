//! Writing files so that what a run wrote survives whatever stops it: atomic replacement,
//! fresh files that never write through a link, the checksum of what was written.

use crate::error::OutputError;
use std::fs::File;
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so the
/// file is always either the old version or the whole new one (never empty or half written,
/// whatever stops the process).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let temporary = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let written = create_fresh(&temporary)
        .and_then(|mut f| f.write_all(bytes).and_then(|_| f.sync_data()))
        .and_then(|_| std::fs::rename(&temporary, path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&temporary);
        return Err(OutputError::at(path, e));
    }
    Ok(())
}

/// The 64-bit FNV-1a hash, fed piece by piece: the checksum of checkpoints and the identity
/// of the probe file a checkpoint continues (not a cryptographic hash: it finds damage and
/// mix-ups, not forgeries).
#[derive(Clone, Copy, Debug)]
pub struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv64 {
    /// Adds `bytes` to the hash.
    pub fn feed(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// The hash of `bytes`.
    pub fn of(bytes: &[u8]) -> u64 {
        let mut h = Self::default();
        h.feed(bytes);
        h.0
    }

    /// The hash of everything fed so far.
    pub fn value(&self) -> u64 {
        self.0
    }
}

/// Creates `path` as a new regular file, never writing through what was there: a symbolic
/// link, or a file with other hard links, is removed first (the output replaces it, the file
/// it pointed to is untouched); a folder, a FIFO, a socket or a device is refused.
/// `create_new` opens with `O_EXCL`, which follows no link, so a link made in between fails
/// the call instead of being followed.
pub fn create_fresh(path: &Path) -> std::io::Result<File> {
    clear_output_path(path)?;
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
}

/// Makes room for a new output at `path`: removes a symbolic link or a regular file there (a
/// writer that then creates the file writes a new one, never through a link), refuses a
/// folder, FIFO, socket or device.
pub fn clear_output_path(path: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.file_type().is_symlink() || meta.file_type().is_file() => {
            std::fs::remove_file(path)
        }
        Ok(_) => Err(std::io::Error::other(
            "is not a regular file (a folder, FIFO, socket or device): refused as an output",
        )),
        Err(_) => Ok(()),
    }
}

/// Whether `path` is a regular file with one link (not a symbolic link, not shared with
/// another name): the only kind of earlier output a resumed run appends to.
pub fn is_plain_file(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| {
        #[cfg(unix)]
        let single = std::os::unix::fs::MetadataExt::nlink(&m) == 1;
        #[cfg(not(unix))]
        let single = true;
        m.file_type().is_file() && single
    })
}
