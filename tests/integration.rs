//! The integration tests, one binary: each file of `tests/` is a module (run one with
//! `cargo test --release --test integration -- sph_mdbc::`). One binary builds the solvers'
//! generic code once and links the library once, where a binary a file built and linked it
//! twenty times; and its tests share the cores to the end instead of each file waiting for
//! its slowest test. `tests/mpi/` stays a binary of its own: its tests start it under
//! `mpirun`.

mod backends;
mod common;
#[cfg(feature = "scene")]
mod custom_parts;
#[cfg(feature = "scene")]
mod facade_errors;
#[cfg(feature = "scene")]
mod library_traps;
mod light_run;
mod mps_dambreak;
mod mps_hydrostatic;
mod mps_operators;
mod mps_seams;
#[cfg(feature = "scene")]
mod mps_walls;
mod operator_properties;
#[cfg(feature = "scene")]
mod run_survival;
#[cfg(feature = "scene")]
mod scene_2d;
#[cfg(all(feature = "scene", feature = "gpu"))]
mod scene_gpu;
#[cfg(feature = "scene")]
mod scene_probes;
#[cfg(feature = "scene")]
mod scene_toml;
mod sph_free_surface;
mod sph_hydrostatic;
mod sph_mdbc;
#[cfg(feature = "scene")]
mod sph_solver;
mod stability;
