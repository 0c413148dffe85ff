//! Neighbour search for **meshfree**.
//!
//! [`CellList`] bins particles on a uniform grid whose cells are at least as wide as the search
//! radius, sorts them by cell with a parallel counting sort (O(N)), and answers "who is within
//! `radius` of particle `i`" by scanning the 3^D surrounding cells. Because cells are stored
//! with axis 0 fastest, the cells of each row of the stencil are contiguous in memory, so a
//! query reads 3^(D−1) contiguous ranges. [`BruteForce`] is the O(N²) reference.
//! [`CachedSearch`] wraps either and stores the neighbours it finds, for solvers that make
//! several passes over positions that have not moved (MPS after its second rebuild).
//!
//! Both implement [`NeighbourSearch`](meshfree_core::NeighbourSearch): `update` returns the
//! [`Permutation`](meshfree_core::Permutation) that the caller applies to every per-particle
//! field, and queries then work in the sorted order.
//!
//! ```
//! use meshfree_core::{NeighbourSearch, Reorder, ParticleKind, ParticleSet, Vector};
//! use meshfree_neighbours::CellList;
//! use rayon::prelude::*;
//!
//! let dp = 0.1_f64;
//! let mut particles = ParticleSet::<f64, 2>::new();
//! for i in 0..10 {
//!     for j in 0..10 {
//!         particles.push(ParticleKind::Fluid, Vector::from([i as f64 * dp, j as f64 * dp]), 1.0);
//!     }
//! }
//! let mut cells = CellList::new(Vector::from([0.0, 0.0]), Vector::from([1.0, 1.0]), 1.5 * dp)?;
//! let perm = cells.update(particles.positions())?.clone();
//! particles.reorder(&perm);
//!
//! // Parallel query: number of neighbours of every particle.
//! let positions = particles.positions();
//! let counts: Vec<usize> = (0..positions.len())
//!     .into_par_iter()
//!     .map(|i| {
//!         let mut n = 0;
//!         cells.for_each_neighbour(positions, i, |_| n += 1);
//!         n
//!     })
//!     .collect();
//! assert_eq!(counts.iter().max(), Some(&8)); // interior points: 4 edges + 4 diagonals
//! # Ok::<(), meshfree_core::NeighbourError>(())
//! ```
#![warn(missing_docs)]

mod brute_force;
mod cached;
mod cell_list;

pub use brute_force::BruteForce;
pub use cached::CachedSearch;
pub use cell_list::CellList;
