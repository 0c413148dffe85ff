//! Particles as flat `f64` records for MPI buffers: every field of a [`ParticleState`], in f64
//! whatever `T` is (exact for `f32` and `f64` values, and for ids and kinds).

use meshfree_core::{ParticleKind, ParticleSet, ParticleState, Real, Vector};

/// The particles of `p` at `indices`, in that order.
pub fn subset<T: Real, const D: usize>(
    p: &ParticleSet<T, D>,
    indices: impl IntoIterator<Item = usize>,
) -> ParticleSet<T, D> {
    let mut set = ParticleSet::new();
    for i in indices {
        set.push_state(p.state(i));
    }
    set
}

/// Length of one particle's record: id, kind, mass, density, pressure, position, velocity.
pub const fn record_len(dimensions: usize) -> usize {
    5 + 2 * dimensions
}

/// Appends particle `state` to `buffer`.
pub fn push_record<T: Real, const D: usize>(buffer: &mut Vec<f64>, state: &ParticleState<T, D>) {
    buffer.push(state.id as f64);
    buffer.push(state.kind as u8 as f64);
    buffer.push(state.mass.to_f64());
    buffer.push(state.density.to_f64());
    buffer.push(state.pressure.to_f64());
    buffer.extend(state.position.iter().map(|c| c.to_f64()));
    buffer.extend(state.velocity.iter().map(|c| c.to_f64()));
}

/// The particle of one record (`record_len(D)` values).
pub fn read_record<T: Real, const D: usize>(record: &[f64]) -> ParticleState<T, D> {
    let kind = match record[1] as u8 {
        0 => ParticleKind::Fluid,
        1 => ParticleKind::Boundary,
        2 => ParticleKind::Wall,
        _ => ParticleKind::Dummy,
    };
    ParticleState {
        id: record[0] as u32,
        kind,
        mass: T::of(record[2]),
        density: T::of(record[3]),
        pressure: T::of(record[4]),
        position: Vector::from_fn(|k, _| T::of(record[5 + k])),
        velocity: Vector::from_fn(|k, _| T::of(record[5 + D + k])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_reads_back_to_the_same_particle() {
        let state = ParticleState::<f32, 3> {
            id: u32::MAX - 3,
            kind: ParticleKind::Boundary,
            position: Vector::from([0.1, -2.5, 3.0e-7]),
            velocity: Vector::from([1.0e-3, 0.0, -7.25]),
            density: 1000.123,
            pressure: -12.5,
            mass: 1.0e-4,
        };
        let mut buffer = Vec::new();
        push_record(&mut buffer, &state);
        push_record(&mut buffer, &state);
        assert_eq!(buffer.len(), 2 * record_len(3));
        assert_eq!(read_record::<f32, 3>(&buffer[record_len(3)..]), state);
    }
}
