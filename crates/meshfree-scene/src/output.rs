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
    let written = File::create(&temporary)
        .and_then(|mut f| f.write_all(bytes).and_then(|_| f.sync_data()))
        .and_then(|_| std::fs::rename(&temporary, path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&temporary);
        return Err(SceneError::io(path, e));
    }
    Ok(())
}

/// `probes.csv`: `time_s,<probe>_<unit>,…`, one row per sample.
pub struct ProbeCsv {
    path: PathBuf,
    out: BufWriter<File>,
    rows_since_flush: usize,
    /// Bytes in the file once every buffered row is flushed.
    bytes: u64,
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
        let file = File::create(path).map_err(|e| SceneError::io(path, e))?;
        let mut csv = Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            rows_since_flush: 0,
            bytes: 0,
        };
        csv.line(&header(columns))?;
        csv.flush()?;
        Ok(csv)
    }

    /// Reopens the `path` of an earlier run for appending, cut back to its first `keep` bytes
    /// (what it held at a checkpoint); errors if it is shorter or its header differs.
    pub fn resume(path: &Path, columns: &[String], keep: u64) -> Result<Self, SceneError> {
        let io = |e: std::io::Error| SceneError::io(path, e);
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
        std::io::Seek::seek(&mut file, std::io::SeekFrom::End(0)).map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            rows_since_flush: 0,
            bytes: keep,
        })
    }

    fn line(&mut self, line: &str) -> Result<(), SceneError> {
        writeln!(self.out, "{line}").map_err(|e| SceneError::io(&self.path, e))?;
        self.bytes += line.len() as u64 + 1;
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
        self.out.flush().map_err(|e| SceneError::io(&self.path, e))
    }

    /// Bytes of the file once flushed (what a checkpoint records).
    pub fn bytes(&self) -> u64 {
        self.bytes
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
        let path = self.dir.join(&name);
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
        let mut file = BufWriter::new(File::create(&path).map_err(|e| SceneError::io(&path, e))?);
        file.write_all(xml.as_bytes())
            .and_then(|_| file.write_all(&data))
            .and_then(|_| file.write_all(b"\n  </AppendedData>\n</VTKFile>\n"))
            .and_then(|_| file.flush())
            .map_err(|e| SceneError::io(&path, e))?;
        self.series.push((time, name));
        self.write_series()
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

fn bytemuck_f64(v: &[f64]) -> &[u8] {
    bytemuck::cast_slice(v)
}

fn bytemuck_i32(v: &[i32]) -> &[u8] {
    bytemuck::cast_slice(v)
}

fn bytemuck_i64(v: &[i64]) -> &[u8] {
    bytemuck::cast_slice(v)
}
