//! Files a run writes: `probes.csv`, VTU snapshots with their `.pvd` series, the run summary.
//! Each is flushed as it goes, so what was written survives a later failure or Ctrl-C.

use crate::dims::lift;
use crate::error::SceneError;
use meshfree_core::ParticleSet;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so the
/// file is always either the old version or the whole new one (never empty or half written,
/// whatever stops the process).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SceneError> {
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
        return Err(SceneError::io(path, e));
    }
    Ok(())
}

/// The 64-bit FNV-1a hash, fed piece by piece: the checksum of checkpoints and the identity
/// of the probe file a checkpoint continues (not a cryptographic hash: it finds damage and
/// mix-ups, not forgeries).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv64 {
    pub(crate) fn feed(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    pub(crate) fn of(bytes: &[u8]) -> u64 {
        let mut h = Self::default();
        h.feed(bytes);
        h.0
    }

    pub(crate) fn value(&self) -> u64 {
        self.0
    }
}

/// Creates `path` as a new regular file, never writing through what was there: a symbolic
/// link, or a file with other hard links, is removed first (the output replaces it, the file
/// it pointed to is untouched); a folder, a FIFO, a socket or a device is refused.
/// `create_new` opens with `O_EXCL`, which follows no link, so a link made in between fails
/// the call instead of being followed.
pub(crate) fn create_fresh(path: &Path) -> std::io::Result<File> {
    clear_output_path(path)?;
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
}

/// Makes room for a new output at `path`: removes a symbolic link or a regular file there (a
/// writer that then creates the file writes a new one, never through a link), refuses a
/// folder, FIFO, socket or device.
pub(crate) fn clear_output_path(path: &Path) -> std::io::Result<()> {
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
fn is_plain_file(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| {
        #[cfg(unix)]
        let single = std::os::unix::fs::MetadataExt::nlink(&m) == 1;
        #[cfg(not(unix))]
        let single = true;
        m.file_type().is_file() && single
    })
}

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
    pub fn create(path: &Path, columns: &[String]) -> Result<Self, SceneError> {
        let file = create_fresh(path).map_err(|e| SceneError::io(path, e))?;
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
    ) -> Result<Self, SceneError> {
        let io = |e: std::io::Error| SceneError::io(path, e);
        if !is_plain_file(path) {
            return Err(SceneError::Io {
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
            return Err(SceneError::Io {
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
            return Err(SceneError::Io {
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

    fn line(&mut self, line: &str) -> Result<(), SceneError> {
        if let Err(e) = writeln!(self.out, "{line}") {
            return Err(self.cut_back(e));
        }
        self.bytes += line.len() as u64 + 1;
        self.hash.feed(line.as_bytes());
        self.hash.feed(b"\n");
        Ok(())
    }

    /// Appends a row; flushes every 100 rows.
    pub fn row(&mut self, time: f64, values: &[f64]) -> Result<(), SceneError> {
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
    pub fn flush(&mut self) -> Result<(), SceneError> {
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
    fn cut_back(&mut self, e: std::io::Error) -> SceneError {
        if let Ok(file) = self.out.get_ref().try_clone() {
            let _ = file.set_len(self.flushed);
            let unwritten = std::mem::replace(&mut self.out, BufWriter::new(file));
            // Dropped without a flush: its buffer is what did not fit.
            let _ = unwritten.into_parts();
            let _ = std::io::Seek::seek(self.out.get_mut(), std::io::SeekFrom::End(0));
        }
        self.bytes = self.flushed;
        SceneError::io(&self.path, e)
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

/// VTU snapshots (`snapshot_NNNNN.vtu`, for ParaView) and the `.pvd` file listing them with
/// their times, rewritten after each snapshot.
pub struct Snapshots {
    dir: PathBuf,
    series: Vec<(f64, String)>,
}

fn append_array(bytes: &mut Vec<u8>, data: &[u8]) -> usize {
    let offset = bytes.len();
    bytes.extend_from_slice(&(data.len() as u64).to_le_bytes());
    bytes.extend_from_slice(data);
    offset
}

impl Snapshots {
    /// Snapshots in `dir`.
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            series: Vec::new(),
        }
    }

    /// Snapshots in `dir` that go on from `series` (time and file of each earlier one, as
    /// [`series`](Self::series) returned it at a checkpoint).
    pub fn resume(dir: &Path, series: Vec<(f64, String)>) -> Self {
        Self {
            dir: dir.to_path_buf(),
            series,
        }
    }

    /// Time and file name of each snapshot written.
    pub fn series(&self) -> &[(f64, String)] {
        &self.series
    }

    /// Writes the particles at `time` (position, velocity, pressure, density, kind, id) as an
    /// unstructured grid of vertices with raw appended binary data, and updates the series.
    /// 2D particles are written in the scene's x–z plane (`y = 0`).
    pub fn write<const D: usize>(
        &mut self,
        time: f64,
        p: &ParticleSet<f64, D>,
    ) -> Result<(), SceneError> {
        let name = format!("snapshot_{:05}.vtu", self.series.len());
        write_vtu(&self.dir.join(&name), p)?;
        self.series.push((time, name));
        self.write_series()
    }

    /// The file of this rank's piece of the next snapshot of a run decomposed over `ranks` MPI
    /// ranks (`snapshot_NNNNN_R.vtu`), and of the `.pvtu` file that joins the pieces.
    pub fn piece_names(&self, rank: usize) -> (String, String) {
        let index = self.series.len();
        (
            format!("snapshot_{index:05}_{rank}.vtu"),
            format!("snapshot_{index:05}.pvtu"),
        )
    }

    /// Writes one rank's piece of the next snapshot (its own particles, as
    /// [`write`](Self::write) writes a whole one) under [`piece_names`](Self::piece_names)'
    /// first name. Then [`write_parallel`](Self::write_parallel) on one rank joins the pieces,
    /// and [`passed_parallel`](Self::passed_parallel) on every other rank counts the snapshot.
    pub fn write_piece<const D: usize>(
        &self,
        rank: usize,
        p: &ParticleSet<f64, D>,
    ) -> Result<(), SceneError> {
        write_vtu(&self.dir.join(self.piece_names(rank).0), p)
    }

    /// The `.pvtu` file of the next snapshot, naming the pieces of ranks `0..ranks` (ParaView
    /// opens it as one dataset), and the series with it.
    pub fn write_parallel(&mut self, time: f64, ranks: usize) -> Result<(), SceneError> {
        let (_, name) = self.piece_names(0);
        let mut xml = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PUnstructuredGrid GhostLevel=\"0\">\n    <PPointData Scalars=\"pressure\" Vectors=\"velocity\">\n",
        );
        for (array, ty, components) in VTU_POINT_ARRAYS {
            xml.push_str(&format!(
                "      <PDataArray type=\"{ty}\" Name=\"{array}\" NumberOfComponents=\"{components}\"/>\n"
            ));
        }
        xml.push_str("    </PPointData>\n    <PPoints>\n      <PDataArray type=\"Float64\" Name=\"position\" NumberOfComponents=\"3\"/>\n    </PPoints>\n");
        for rank in 0..ranks {
            xml.push_str(&format!(
                "    <Piece Source=\"{}\"/>\n",
                self.piece_names(rank).0
            ));
        }
        xml.push_str("  </PUnstructuredGrid>\n</VTKFile>\n");
        write_atomic(&self.dir.join(&name), xml.as_bytes())?;
        self.series.push((time, name));
        self.write_series()
    }

    /// Counts the next snapshot of a decomposed run on a rank that does not write its
    /// `.pvtu` file, so that every rank names the next pieces alike.
    pub fn passed_parallel(&mut self, time: f64) {
        let (_, name) = self.piece_names(0);
        self.series.push((time, name));
    }

    fn write_series(&self) -> Result<(), SceneError> {
        let path = self.dir.join("snapshots.pvd");
        let mut xml = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n",
        );
        for (t, name) in &self.series {
            xml.push_str(&format!(
                "    <DataSet timestep=\"{t:.6}\" part=\"0\" file=\"{name}\"/>\n"
            ));
        }
        xml.push_str("  </Collection>\n</VTKFile>\n");
        write_atomic(&path, xml.as_bytes())
    }
}

/// The point arrays of a snapshot (name, VTK type, components), as the VTU and PVTU files
/// declare them.
const VTU_POINT_ARRAYS: [(&str, &str, usize); 5] = [
    ("velocity", "Float64", 3),
    ("pressure", "Float64", 1),
    ("density", "Float64", 1),
    ("kind", "Int32", 1),
    ("id", "Int32", 1),
];

/// Writes the particles (position, velocity, pressure, density, kind, id) as an unstructured
/// grid of vertices with raw appended binary data.
fn write_vtu<const D: usize>(path: &Path, p: &ParticleSet<f64, D>) -> Result<(), SceneError> {
    let n = p.len();

    let mut data = Vec::new();
    let mut arrays = String::new();
    let mut point_data = String::new();
    let positions: Vec<f64> = p
        .positions()
        .iter()
        .flat_map(|x| lift::<D>(x.as_slice()))
        .collect();
    let off_points = append_array(&mut data, bytemuck_f64(&positions));
    let mut add = |xml: &mut String, name: &str, ty: &str, comps: usize, bytes: &[u8]| {
        let offset = append_array(&mut data, bytes);
        xml.push_str(&format!(
                "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{offset}\"/>\n"
            ));
    };
    let velocities: Vec<f64> = p
        .velocities()
        .iter()
        .flat_map(|x| lift::<D>(x.as_slice()))
        .collect();
    add(
        &mut point_data,
        "velocity",
        "Float64",
        3,
        bytemuck_f64(&velocities),
    );
    add(
        &mut point_data,
        "pressure",
        "Float64",
        1,
        bytemuck_f64(p.pressures()),
    );
    add(
        &mut point_data,
        "density",
        "Float64",
        1,
        bytemuck_f64(p.densities()),
    );
    let kinds: Vec<i32> = p.kinds().iter().map(|&k| k as i32).collect();
    add(&mut point_data, "kind", "Int32", 1, bytemuck_i32(&kinds));
    let ids: Vec<i32> = p.ids().iter().map(|&i| i as i32).collect();
    add(&mut point_data, "id", "Int32", 1, bytemuck_i32(&ids));
    let connectivity: Vec<i64> = (0..n as i64).collect();
    let offsets: Vec<i64> = (1..=n as i64).collect();
    let types = vec![1u8; n]; // VTK_VERTEX
    add(
        &mut arrays,
        "connectivity",
        "Int64",
        1,
        bytemuck_i64(&connectivity),
    );
    add(&mut arrays, "offsets", "Int64", 1, bytemuck_i64(&offsets));
    add(&mut arrays, "types", "UInt8", 1, &types);
    let xml = format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n      <PointData Scalars=\"pressure\" Vectors=\"velocity\">\n{point_data}      </PointData>\n      <Points>\n        <DataArray type=\"Float64\" Name=\"position\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{off_points}\"/>\n      </Points>\n      <Cells>\n{arrays}      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n  <AppendedData encoding=\"raw\">\n   _"
        );
    let mut file = BufWriter::new(create_fresh(path).map_err(|e| SceneError::io(path, e))?);
    file.write_all(xml.as_bytes())
        .and_then(|_| file.write_all(&data))
        .and_then(|_| file.write_all(b"\n  </AppendedData>\n</VTKFile>\n"))
        .and_then(|_| file.flush())
        .map_err(|e| SceneError::io(path, e))
}

fn bytemuck_f64(v: &[f64]) -> &[u8] {
    bytemuck::cast_slice(v)
}

fn bytemuck_i32(v: &[i32]) -> &[u8] {
    bytemuck::cast_slice(v)
}

fn bytemuck_i64(v: &[i64]) -> &[u8] {
    bytemuck::cast_slice(v)
}
