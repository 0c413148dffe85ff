//! VTU snapshots (ParaView's XML unstructured grid, raw appended binary) and their PVD index.

use crate::error::OutputError;
use crate::files::{create_fresh, write_atomic};
use meshfree_core::{ParticleSet, Real};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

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
    pub fn write<T: Real, const D: usize>(
        &mut self,
        time: f64,
        p: &ParticleSet<T, D>,
    ) -> Result<(), OutputError> {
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
    pub fn write_piece<T: Real, const D: usize>(
        &self,
        rank: usize,
        p: &ParticleSet<T, D>,
    ) -> Result<(), OutputError> {
        write_vtu(&self.dir.join(self.piece_names(rank).0), p)
    }

    /// The `.pvtu` file of the next snapshot, naming the pieces of ranks `0..ranks` (ParaView
    /// opens it as one dataset), and the series with it.
    pub fn write_parallel(&mut self, time: f64, ranks: usize) -> Result<(), OutputError> {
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

    fn write_series(&self) -> Result<(), OutputError> {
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
fn write_vtu<T: Real, const D: usize>(
    path: &Path,
    p: &ParticleSet<T, D>,
) -> Result<(), OutputError> {
    let n = p.len();

    let mut data = Vec::new();
    let mut arrays = String::new();
    let mut point_data = String::new();
    let positions: Vec<f64> = p
        .positions()
        .iter()
        .flat_map(|x| lift::<T, D>(x.as_slice()))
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
        .flat_map(|x| lift::<T, D>(x.as_slice()))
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
        bytemuck_f64(&widened(p.pressures())),
    );
    add(
        &mut point_data,
        "density",
        "Float64",
        1,
        bytemuck_f64(&widened(p.densities())),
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
    let mut file = BufWriter::new(create_fresh(path).map_err(|e| OutputError::at(path, e))?);
    file.write_all(xml.as_bytes())
        .and_then(|_| file.write_all(&data))
        .and_then(|_| file.write_all(b"\n  </AppendedData>\n</VTKFile>\n"))
        .and_then(|_| file.flush())
        .map_err(|e| OutputError::at(path, e))
}

/// Coordinates in the solver's `D` axes as a point of 3D space: 2D particles in the x–z plane
/// (`y = 0`, as DualSPHysics writes its 2D cases), 1D ones on the x axis.
fn lift<T: Real, const D: usize>(x: &[T]) -> [f64; 3] {
    let mut p = [0.0; 3];
    for (k, &c) in x.iter().enumerate().take(3) {
        let axis = if D == 2 && k == 1 { 2 } else { k };
        p[axis] = c.to_f64();
    }
    p
}

/// Values in f64, as every snapshot stores them whatever the solver's precision (an f32 value
/// widens exactly).
fn widened<T: Real>(v: &[T]) -> Vec<f64> {
    v.iter().map(|c| c.to_f64()).collect()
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
