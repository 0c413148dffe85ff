//! `probes.csv`: one row per sample time, flushed as it goes.

use crate::error::OutputError;
use crate::files::{create_fresh, is_plain_file, Fnv64};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// `probes.csv`: `time_s,<probe>_<unit>,…`, one row per sample.
pub struct ProbeCsv {
    path: PathBuf,
    out: BufWriter<File>,
    rows_since_flush: usize,
    /// Bytes in the file once every buffered row is flushed.
    bytes: u64,
    /// [`Fnv64`] of those bytes.
    hash: Fnv64,
    /// Bytes known to be in the file: what it is cut back to when a write fails, so that no
    /// half row is left at its end.
    flushed: u64,
}

fn header(columns: &[String]) -> String {
    let mut header = String::from("time_s");
    for c in columns {
        header.push(',');
        header.push_str(c);
    }
    header
}

impl ProbeCsv {
    /// Creates `path` and writes the header.
    pub fn create(path: &Path, columns: &[String]) -> Result<Self, OutputError> {
        let file = create_fresh(path).map_err(|e| OutputError::at(path, e))?;
        let mut csv = Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            rows_since_flush: 0,
            bytes: 0,
            hash: Fnv64::default(),
            flushed: 0,
        };
        csv.line(&header(columns))?;
        csv.flush()?;
        Ok(csv)
    }

    /// Reopens the `path` of an earlier run for appending, cut back to its first `keep` bytes
    /// (what it held at a checkpoint); errors if it is shorter, its header differs, it is not
    /// a plain file (a link), or its first `keep` bytes do not hash to `expected_hash` (the
    /// [`ProbeCsv::content_hash`] the checkpoint recorded: the file is not the one it continues).
    pub fn resume(
        path: &Path,
        columns: &[String],
        keep: u64,
        expected_hash: u64,
    ) -> Result<Self, OutputError> {
        let io = |e: std::io::Error| OutputError::at(path, e);
        if !is_plain_file(path) {
            return Err(OutputError {
                path: path.display().to_string(),
                message: "is not a plain file of this run (a link, or shared with another \
                          name): a resumed run does not append to it"
                    .into(),
            });
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(io)?;
        let length = file.metadata().map_err(io)?.len();
        let mut first = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(&mut file), &mut first)
            .map_err(io)?;
        if length < keep || first.trim_end() != header(columns) {
            return Err(OutputError {
                path: path.display().to_string(),
                message: format!(
                    "does not continue the checkpoint ({length} bytes, {keep} expected, header `{}`)",
                    first.trim_end()
                ),
            });
        }
        file.set_len(keep).map_err(io)?;
        std::io::Seek::seek(&mut file, std::io::SeekFrom::Start(0)).map_err(io)?;
        let mut kept = Vec::with_capacity(keep as usize);
        std::io::Read::read_to_end(&mut std::io::Read::take(&mut file, keep), &mut kept)
            .map_err(io)?;
        let mut hash = Fnv64::default();
        hash.feed(&kept);
        if hash.value() != expected_hash {
            return Err(OutputError {
                path: path.display().to_string(),
                message: format!(
                    "its first {keep} bytes are not the rows the checkpoint continues (hash \
                     {:016x}, the checkpoint's {expected_hash:016x}): the checkpoint is of \
                     another run, or the file was changed",
                    hash.value()
                ),
            });
        }
        std::io::Seek::seek(&mut file, std::io::SeekFrom::End(0)).map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            rows_since_flush: 0,
            bytes: keep,
            hash,
            flushed: keep,
        })
    }

    fn line(&mut self, line: &str) -> Result<(), OutputError> {
        if let Err(e) = writeln!(self.out, "{line}") {
            return Err(self.cut_back(e));
        }
        self.bytes += line.len() as u64 + 1;
        self.hash.feed(line.as_bytes());
        self.hash.feed(b"\n");
        Ok(())
    }

    /// Appends a row; flushes every 100 rows.
    pub fn row(&mut self, time: f64, values: &[f64]) -> Result<(), OutputError> {
        let mut line = format!("{time:.6}");
        for v in values {
            line.push_str(&format!(",{v:.6e}"));
        }
        self.line(&line)?;
        self.rows_since_flush += 1;
        if self.rows_since_flush >= 100 {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes buffered rows to the file.
    pub fn flush(&mut self) -> Result<(), OutputError> {
        self.rows_since_flush = 0;
        match self.out.flush() {
            Ok(()) => {
                self.flushed = self.bytes;
                Ok(())
            }
            Err(e) => Err(self.cut_back(e)),
        }
    }

    /// After a failed write (a full disk): drops the rows still buffered and cuts the file
    /// back to the rows known to be whole, so it ends on a complete row.
    fn cut_back(&mut self, e: std::io::Error) -> OutputError {
        if let Ok(file) = self.out.get_ref().try_clone() {
            let _ = file.set_len(self.flushed);
            let unwritten = std::mem::replace(&mut self.out, BufWriter::new(file));
            // Dropped without a flush: its buffer is what did not fit.
            let _ = unwritten.into_parts();
            let _ = std::io::Seek::seek(self.out.get_mut(), std::io::SeekFrom::End(0));
        }
        self.bytes = self.flushed;
        OutputError::at(&self.path, e)
    }

    /// Bytes of the file once flushed (what a checkpoint records).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// The FNV-1a hash of those bytes (what a checkpoint records, to know its file again).
    pub fn content_hash(&self) -> u64 {
        self.hash.value()
    }
}
