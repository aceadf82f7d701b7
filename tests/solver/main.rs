//! The solver against closed forms from the literature and conservation laws, never
//! against its own earlier output: one test binary, a file for each thing it guards.

#[path = "../common/mod.rs"]
mod common;

mod coarse;
mod conservation;
mod contact;
mod determinism;
mod form_factors;
mod large_meshes;
mod scenes;
mod shadows;
mod triangle_form_factors;
mod triangles;
