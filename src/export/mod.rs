//! What a run gives the world: a solution in exchange formats and the table of a
//! finished run's outputs. [`outputs`] is the one table of outputs (image.png,
//! image.ppm, patches.json, mesh.png: each one entry) that the service and the command
//! line make, store, serve and write from; [`patches`] is the patch JSON
//! (`docs/patches-json.md`).

pub mod outputs;
pub mod patches;

pub use outputs::{EncodeError, Output, Product, UnknownOutput, OUTPUTS};
pub use patches::{PatchJson, PatchesJson, StatsJson, SurfaceJson};
