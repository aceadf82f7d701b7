//! gnrad: progressive-refinement radiosity for Gn scene scripts.
//!
//! Data flows one way: script text --[`gn`]--> `Ast` --[`scene`]--> `Scene`
//! --[`mesh`]--> `Mesh` --[`solve`]--> `Solution` --[`render`]--> image, and
//! [`pipeline`] runs that sequence for the command line ([`cli`]) and the service's
//! workers ([`service`], over the job [`store`]). Each module imports only the layers
//! below it (`tests/layers.rs` holds the order); see `ARCHITECTURE.md`.

pub mod cli;
pub mod export;
pub mod geom;
pub mod gn;
pub mod mesh;
pub mod pipeline;
pub mod render;
pub mod scene;
pub mod service;
pub mod solve;
pub mod store;
