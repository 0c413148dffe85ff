//! Saved solver state for checkpoints and restarts: a [`StateRecord`] of named columns
//! (numbers, bytes, text), written in a small little-endian binary format that reads back bit
//! for bit, and the [`Checkpoint`] trait by which a solver saves itself into one and restores
//! itself from one.
//!
//! A checkpoint holds what a solver cannot rebuild from its set-up: the particles in their
//! current memory order, the fields that carry from one step to the next, the clock and the
//! counters. Everything a solver derives from its parameters, kernel, boundary model and
//! motions is built again by the code that built the solver, which then calls
//! [`Checkpoint::restore_state`].
//!
//! ```
//! use meshfree_core::state::StateRecord;
//!
//! let mut record = StateRecord::new();
//! record.put_f64s("pressure", vec![0.0, 981.0]);
//! record.put_u64("steps", 42);
//! let bytes = record.to_bytes();
//! let back = StateRecord::from_bytes(&bytes).unwrap();
//! assert_eq!(back.f64s("pressure").unwrap(), &[0.0, 981.0]);
//! assert_eq!(back.u64("steps").unwrap(), 42);
//! assert!(back.u64("time").is_err());
//! ```

use crate::particles::{ParticleKind, ParticleSet};
use crate::real::{Real, Vector};

/// The first bytes of a record: the format and its version.
const MAGIC: &[u8; 8] = b"MFSTATE1";

/// One named column of a [`StateRecord`].
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    /// 64-bit floats (f32 fields are widened, which is exact).
    F64(Vec<f64>),
    /// Unsigned 64-bit integers.
    U64(Vec<u64>),
    /// Unsigned 32-bit integers (ids, indices).
    U32(Vec<u32>),
    /// Bytes (kinds, flags).
    U8(Vec<u8>),
    /// UTF-8 text (warnings, a scene definition).
    Text(String),
}

impl Column {
    fn tag(&self) -> u8 {
        match self {
            Self::F64(_) => 1,
            Self::U64(_) => 2,
            Self::U32(_) => 3,
            Self::U8(_) => 4,
            Self::Text(_) => 5,
        }
    }

    fn type_name(&self) -> &'static str {
        match self {
            Self::F64(_) => "f64",
            Self::U64(_) => "u64",
            Self::U32(_) => "u32",
            Self::U8(_) => "bytes",
            Self::Text(_) => "text",
        }
    }
}

/// What can be wrong with a saved state.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum StateError {
    /// The record has no column of this name.
    Missing {
        /// The column.
        name: String,
    },
    /// The column holds another type.
    WrongType {
        /// The column.
        name: String,
        /// The type asked for.
        expected: &'static str,
        /// The type stored.
        found: &'static str,
    },
    /// The column has the wrong number of values.
    WrongLength {
        /// The column.
        name: String,
        /// The length the reader needs.
        expected: usize,
        /// The length stored.
        found: usize,
    },
    /// The bytes are not a record (wrong magic, truncated, a bad tag or length).
    Corrupt {
        /// What is wrong.
        reason: String,
    },
    /// The record does not belong to the solver it is restored into (another scene, another
    /// method, other solids).
    Mismatch {
        /// What differs.
        reason: String,
    },
    /// The solver could not produce or take its state (a GPU transfer failed).
    Unavailable {
        /// Why.
        reason: String,
    },
}

impl std::fmt::Display for StateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Missing { name } => write!(f, "saved state has no `{name}`"),
            Self::WrongType {
                name,
                expected,
                found,
            } => write!(f, "saved `{name}` is {found}, expected {expected}"),
            Self::WrongLength {
                name,
                expected,
                found,
            } => write!(f, "saved `{name}` has {found} values, expected {expected}"),
            Self::Corrupt { reason } => write!(f, "saved state is corrupt: {reason}"),
            Self::Mismatch { reason } => {
                write!(f, "saved state does not match this solver: {reason}")
            }
            Self::Unavailable { reason } => {
                write!(f, "the solver's state is unavailable: {reason}")
            }
        }
    }
}

impl std::error::Error for StateError {}

/// Named columns of saved state, in insertion order (see the [module](self) docs).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StateRecord {
    entries: Vec<(String, Column)>,
}

macro_rules! column_access {
    ($put:ident, $get:ident, $variant:ident, $ty:ty, $name:literal) => {
        /// Stores a column (replacing one of the same name).
        pub fn $put(&mut self, name: &str, values: Vec<$ty>) {
            self.put(name, Column::$variant(values));
        }

        /// A stored column.
        pub fn $get(&self, name: &str) -> Result<&[$ty], StateError> {
            match self.get(name)? {
                Column::$variant(v) => Ok(v),
                other => Err(StateError::WrongType {
                    name: name.into(),
                    expected: $name,
                    found: other.type_name(),
                }),
            }
        }
    };
}

impl StateRecord {
    /// An empty record.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stores `column` under `name`, replacing a column of the same name.
    pub fn put(&mut self, name: &str, column: Column) {
        match self.entries.iter_mut().find(|(n, _)| n == name) {
            Some(entry) => entry.1 = column,
            None => self.entries.push((name.to_string(), column)),
        }
    }

    /// The column `name`.
    pub fn get(&self, name: &str) -> Result<&Column, StateError> {
        self.entries
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c)
            .ok_or_else(|| StateError::Missing { name: name.into() })
    }

    /// The names of the columns, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(n, _)| n.as_str())
    }

    column_access!(put_f64s, f64s, F64, f64, "f64");
    column_access!(put_u64s, u64s, U64, u64, "u64");
    column_access!(put_u32s, u32s, U32, u32, "u32");
    column_access!(put_bytes, bytes, U8, u8, "bytes");

    /// Stores one float.
    pub fn put_f64(&mut self, name: &str, value: f64) {
        self.put_f64s(name, vec![value]);
    }

    /// One stored float.
    pub fn f64(&self, name: &str) -> Result<f64, StateError> {
        single(name, self.f64s(name)?)
    }

    /// Stores one integer.
    pub fn put_u64(&mut self, name: &str, value: u64) {
        self.put_u64s(name, vec![value]);
    }

    /// One stored integer.
    pub fn u64(&self, name: &str) -> Result<u64, StateError> {
        single(name, self.u64s(name)?)
    }

    /// Stores text.
    pub fn put_text(&mut self, name: &str, text: impl Into<String>) {
        self.put(name, Column::Text(text.into()));
    }

    /// Stored text.
    pub fn text(&self, name: &str) -> Result<&str, StateError> {
        match self.get(name)? {
            Column::Text(t) => Ok(t),
            other => Err(StateError::WrongType {
                name: name.into(),
                expected: "text",
                found: other.type_name(),
            }),
        }
    }

    /// Marks the record as the state of a `kind` of solver (`"sph"`, `"mps"`, …).
    pub fn put_solver(&mut self, kind: &str) {
        self.put_text("solver", kind);
    }

    /// [`StateError::Mismatch`] unless the record is the state of a `kind` solver.
    pub fn expect_solver(&self, kind: &str) -> Result<(), StateError> {
        let saved = self.text("solver")?;
        if saved == kind {
            Ok(())
        } else {
            Err(StateError::Mismatch {
                reason: format!("the state is of an `{saved}` solver, this one is `{kind}`"),
            })
        }
    }

    /// Stores lines of text (joined by `\n`; a line must not contain one).
    pub fn put_lines(&mut self, name: &str, lines: &[String]) {
        self.put_text(name, lines.join("\n"));
    }

    /// Stored lines of text.
    pub fn lines(&self, name: &str) -> Result<Vec<String>, StateError> {
        let text = self.text(name)?;
        Ok(if text.is_empty() {
            Vec::new()
        } else {
            text.split('\n').map(str::to_string).collect()
        })
    }

    /// Stores vectors of dimension `D` as `D` interleaved floats.
    pub fn put_vectors<T: Real, const D: usize>(&mut self, name: &str, values: &[Vector<T, D>]) {
        let flat = values
            .iter()
            .flat_map(|v| v.iter().map(|c| c.to_f64()))
            .collect();
        self.put_f64s(name, flat);
    }

    /// Stored vectors of dimension `D`, `count` of them.
    pub fn vectors<T: Real, const D: usize>(
        &self,
        name: &str,
        count: usize,
    ) -> Result<Vec<Vector<T, D>>, StateError> {
        let flat = self.f64s(name)?;
        check_length(name, count * D, flat.len())?;
        Ok(flat
            .chunks_exact(D)
            .map(|c| Vector::from_fn(|k, _| T::of(c[k])))
            .collect())
    }

    /// Stores scalars of any precision.
    pub fn put_reals<T: Real>(&mut self, name: &str, values: &[T]) {
        self.put_f64s(name, values.iter().map(|v| v.to_f64()).collect());
    }

    /// Stored scalars, `count` of them.
    pub fn reals<T: Real>(&self, name: &str, count: usize) -> Result<Vec<T>, StateError> {
        let values = self.f64s(name)?;
        check_length(name, count, values.len())?;
        Ok(values.iter().map(|&v| T::of(v)).collect())
    }

    /// Stores every field of `particles` under `prefix` (`prefix.position`, …).
    pub fn put_particles<T: Real, const D: usize>(
        &mut self,
        prefix: &str,
        particles: &ParticleSet<T, D>,
    ) {
        self.put_vectors(&format!("{prefix}.position"), &particles.position);
        self.put_vectors(&format!("{prefix}.velocity"), &particles.velocity);
        self.put_reals(&format!("{prefix}.density"), &particles.density);
        self.put_reals(&format!("{prefix}.pressure"), &particles.pressure);
        self.put_reals(&format!("{prefix}.mass"), &particles.mass);
        self.put_bytes(
            &format!("{prefix}.kind"),
            particles.kind.iter().map(|&k| k as u8).collect(),
        );
        self.put_u32s(&format!("{prefix}.id"), particles.id.clone());
    }

    /// The particles stored under `prefix`, in their saved order.
    pub fn particles<T: Real, const D: usize>(
        &self,
        prefix: &str,
    ) -> Result<ParticleSet<T, D>, StateError> {
        let ids = self.u32s(&format!("{prefix}.id"))?.to_vec();
        let n = ids.len();
        let kind_name = format!("{prefix}.kind");
        let kinds = self.bytes(&kind_name)?;
        check_length(&kind_name, n, kinds.len())?;
        let kind = kinds
            .iter()
            .map(|&k| match k {
                0 => Ok(ParticleKind::Fluid),
                1 => Ok(ParticleKind::Boundary),
                2 => Ok(ParticleKind::Wall),
                3 => Ok(ParticleKind::Dummy),
                other => Err(StateError::Corrupt {
                    reason: format!("`{kind_name}` holds the unknown kind {other}"),
                }),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ParticleSet::from_fields(
            self.vectors(&format!("{prefix}.position"), n)?,
            self.vectors(&format!("{prefix}.velocity"), n)?,
            self.reals(&format!("{prefix}.density"), n)?,
            self.reals(&format!("{prefix}.pressure"), n)?,
            self.reals(&format!("{prefix}.mass"), n)?,
            kind,
            ids,
        ))
    }

    /// The record as bytes: the magic, the column count, then per column its name, type tag,
    /// length and little-endian values.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(self.entries.len() as u64).to_le_bytes());
        for (name, column) in &self.entries {
            out.extend_from_slice(&(name.len() as u64).to_le_bytes());
            out.extend_from_slice(name.as_bytes());
            out.push(column.tag());
            match column {
                Column::F64(v) => {
                    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
                    v.iter()
                        .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
                }
                Column::U64(v) => {
                    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
                    v.iter()
                        .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
                }
                Column::U32(v) => {
                    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
                    v.iter()
                        .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
                }
                Column::U8(v) => {
                    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
                    out.extend_from_slice(v);
                }
                Column::Text(t) => {
                    out.extend_from_slice(&(t.len() as u64).to_le_bytes());
                    out.extend_from_slice(t.as_bytes());
                }
            }
        }
        out
    }

    /// Reads what [`to_bytes`](Self::to_bytes) wrote; any truncation, unknown tag or length
    /// beyond the end is [`StateError::Corrupt`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, StateError> {
        let mut reader = Reader { bytes, at: 0 };
        if reader.take(MAGIC.len())? != MAGIC {
            return Err(StateError::Corrupt {
                reason: "not a meshfree state file (wrong magic bytes)".into(),
            });
        }
        let count = reader.u64()?;
        let mut record = Self::new();
        for _ in 0..count {
            let name_len = reader.length(1)?;
            let name = std::str::from_utf8(reader.take(name_len)?)
                .map_err(|_| StateError::Corrupt {
                    reason: "a column name is not UTF-8".into(),
                })?
                .to_string();
            let tag = reader.take(1)?[0];
            let column = match tag {
                1 => Column::F64(reader.words(f64::from_le_bytes)?),
                2 => Column::U64(reader.words(u64::from_le_bytes)?),
                3 => Column::U32(reader.words(u32::from_le_bytes)?),
                4 => {
                    let n = reader.length(1)?;
                    Column::U8(reader.take(n)?.to_vec())
                }
                5 => {
                    let n = reader.length(1)?;
                    Column::Text(
                        std::str::from_utf8(reader.take(n)?)
                            .map_err(|_| StateError::Corrupt {
                                reason: format!("text `{name}` is not UTF-8"),
                            })?
                            .to_string(),
                    )
                }
                other => {
                    return Err(StateError::Corrupt {
                        reason: format!("column `{name}` has the unknown type tag {other}"),
                    })
                }
            };
            record.put(&name, column);
        }
        if reader.at != bytes.len() {
            return Err(StateError::Corrupt {
                reason: format!("{} bytes after the last column", bytes.len() - reader.at),
            });
        }
        Ok(record)
    }
}

fn single<T: Copy>(name: &str, values: &[T]) -> Result<T, StateError> {
    check_length(name, 1, values.len())?;
    Ok(values[0])
}

/// [`StateError::WrongLength`] unless `found == expected`.
pub fn check_length(name: &str, expected: usize, found: usize) -> Result<(), StateError> {
    if expected == found {
        Ok(())
    } else {
        Err(StateError::WrongLength {
            name: name.into(),
            expected,
            found,
        })
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], StateError> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| StateError::Corrupt {
                reason: format!(
                    "truncated: {n} bytes wanted at offset {} of {}",
                    self.at,
                    self.bytes.len()
                ),
            })?;
        let slice = &self.bytes[self.at..end];
        self.at = end;
        Ok(slice)
    }

    /// A length-prefixed column of `N`-byte little-endian words.
    fn words<const N: usize, X>(&mut self, decode: fn([u8; N]) -> X) -> Result<Vec<X>, StateError> {
        let n = self.length(N)?;
        Ok(self
            .take(N * n)?
            .chunks_exact(N)
            .map(|c| decode(c.try_into().expect("N bytes")))
            .collect())
    }

    fn u64(&mut self) -> Result<u64, StateError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }

    /// A count of items of `size` bytes that fits in what is left (so a corrupt length can
    /// never ask for more memory than the file holds).
    fn length(&mut self, size: usize) -> Result<usize, StateError> {
        let n = self.u64()?;
        let left = (self.bytes.len() - self.at) / size;
        if n > left as u64 {
            return Err(StateError::Corrupt {
                reason: format!("a length of {n} exceeds the {left} items left in the file"),
            });
        }
        Ok(n as usize)
    }
}

/// A solver that can save its state into a [`StateRecord`] and restore it, so that a run can
/// stop and go on from where it stopped with the same answers.
///
/// The solver restored into is built the way the saved one was (same particles at t = 0,
/// parameters, kernel, boundary model, motions); `restore_state` then replaces what evolved.
///
/// # Example
/// A clock that stops and goes on:
/// ```
/// use meshfree_core::{Checkpoint, StateError, StateRecord};
///
/// struct Clock { time: f64, steps: u64 }
/// impl Checkpoint for Clock {
///     fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError> {
///         record.put_f64("clock.time", self.time);
///         record.put_u64("clock.steps", self.steps);
///         Ok(())
///     }
///     fn restore_state(&mut self, record: &StateRecord) -> Result<(), StateError> {
///         self.time = record.f64("clock.time")?;
///         self.steps = record.u64("clock.steps")?;
///         Ok(())
///     }
/// }
/// let mut running = Clock { time: 0.25, steps: 7 };
/// let mut record = StateRecord::new();
/// running.save_state(&mut record).unwrap();
/// let mut resumed = Clock { time: 0.0, steps: 0 };
/// resumed.restore_state(&record).unwrap();
/// assert_eq!((resumed.time, resumed.steps), (0.25, 7));
/// assert!(Clock { time: 0.0, steps: 0 }.restore_state(&StateRecord::new()).is_err());
/// ```
pub trait Checkpoint {
    /// Adds the solver's state to `record` (a GPU backend downloads it first, which can fail).
    fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError>;

    /// Replaces the solver's state by the one in `record`; errors if the record is not of this
    /// kind of solver or of another set-up (other solids, another particle count).
    fn restore_state(&mut self, record: &StateRecord) -> Result<(), StateError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn particles_and_columns_read_back_bit_for_bit() {
        let mut particles = ParticleSet::<f32, 3>::new();
        particles.push(ParticleKind::Fluid, Vector::from([0.1, 0.2, 0.3]), 1.0);
        particles.push(
            ParticleKind::Wall,
            Vector::from([1.0 / 3.0, 0.0, -0.0]),
            2.5,
        );
        particles.velocities_mut()[0] = Vector::from([f32::MIN_POSITIVE, 1e-30, -7.0]);
        let mut record = StateRecord::new();
        record.put_particles("p", &particles);
        record.put_lines("warnings", &["a".into(), "b c".into()]);
        record.put_u64("steps", u64::MAX);
        let back = StateRecord::from_bytes(&record.to_bytes()).unwrap();
        assert_eq!(back, record);
        let restored: ParticleSet<f32, 3> = back.particles("p").unwrap();
        assert_eq!(restored.positions(), particles.positions());
        assert_eq!(restored.velocities(), particles.velocities());
        assert_eq!(restored.kinds(), particles.kinds());
        assert_eq!(restored.ids(), particles.ids());
        assert_eq!(back.lines("warnings").unwrap(), vec!["a", "b c"]);
    }

    #[test]
    fn truncated_or_foreign_bytes_are_corrupt_not_a_panic() {
        let mut record = StateRecord::new();
        record.put_f64s("x", vec![1.0; 10]);
        let bytes = record.to_bytes();
        for cut in 0..bytes.len() {
            assert!(matches!(
                StateRecord::from_bytes(&bytes[..cut]),
                Err(StateError::Corrupt { .. })
            ));
        }
        let mut huge = bytes.clone();
        // The length of column `x` (after magic, count, name length, name, tag).
        let at = 8 + 8 + 8 + 1 + 1;
        huge[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(
            StateRecord::from_bytes(&huge),
            Err(StateError::Corrupt { .. })
        ));
        assert!(StateRecord::from_bytes(b"not a state file").is_err());
    }
}
