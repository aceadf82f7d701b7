//! A finished run's outputs, in one table: [`OUTPUTS`] (the image as PNG and PPM, the
//! patch JSON, and `mesh.png`, the image with the solver's mesh drawn over it). Each
//! entry names its file (`image.png`), its media type, the field of the job JSON's
//! `links` that points to it, and the function that makes its bytes from the run's
//! [`Product`].
//!
//! Everything else follows the table: the service's worker makes every output and
//! stores it under its name, the API serves each at `/v1/jobs/{id}/NAME` and links it
//! under its link name, and `gnrad render -o FILE` writes the first output whose
//! extension FILE has (`--mesh FILE` writes the overlay). A new output format is one
//! entry here, plus its path and link in `api/openapi.yaml` (the contract test asks for
//! both).

use std::fmt;

use crate::mesh::Mesh;
use crate::render::overlay::overlay;
use crate::render::{encode_png, write_ppm, Image, ImageError};
use crate::scene::Scene;
use crate::solve::Solution;

/// What a finished run has made, from which each output is encoded.
#[derive(Clone, Copy)]
pub struct Product<'a> {
    pub scene: &'a Scene,
    pub mesh: &'a Mesh,
    pub solution: &'a Solution,
    /// The camera's final image.
    pub image: &'a Image,
    /// The mesh the solver ended on (with `mesh fixed`, `mesh` itself).
    pub solver_mesh: &'a Mesh,
}

impl Product<'_> {
    /// The final image with the edges of the solver's elements and patches drawn over it.
    pub fn mesh_overlay(&self) -> Image {
        overlay(self.scene, self.solver_mesh, self.image)
    }
}

/// One output of a finished run.
pub struct Output {
    /// Its file name: the artifact's name in the store and the last segment of its URL.
    pub name: &'static str,
    /// Its media type, as the API serves it.
    pub media_type: &'static str,
    /// The field of the job JSON's `links` that holds its URL.
    pub link: &'static str,
    /// Makes its bytes.
    pub encode: fn(&Product) -> Result<Vec<u8>, EncodeError>,
}

/// Every output of a finished run, in the order the job JSON links them.
pub const OUTPUTS: &[Output] = &[
    Output { name: "image.png", media_type: "image/png", link: "image_png", encode: png },
    Output { name: "image.ppm", media_type: "image/x-portable-pixmap", link: "image_ppm", encode: ppm },
    Output { name: "patches.json", media_type: "application/json", link: "patches", encode: patches },
    Output { name: "mesh.png", media_type: "image/png", link: "mesh_png", encode: mesh_png },
];

fn png(product: &Product) -> Result<Vec<u8>, EncodeError> {
    Ok(encode_png(product.image)?)
}

fn ppm(product: &Product) -> Result<Vec<u8>, EncodeError> {
    let mut out = Vec::with_capacity(product.image.pixels.len() * 3 + 20);
    write_ppm(product.image, &mut out)?;
    Ok(out)
}

fn mesh_png(product: &Product) -> Result<Vec<u8>, EncodeError> {
    Ok(encode_png(&product.mesh_overlay())?)
}

fn patches(product: &Product) -> Result<Vec<u8>, EncodeError> {
    Ok(super::patches::to_json(product.scene, product.mesh, product.solution)?)
}

/// Why an output could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

impl Output {
    /// What its name ends in after the last dot: `png`.
    pub fn extension(&self) -> &'static str {
        self.name.rsplit_once('.').map_or("", |(_, ext)| ext)
    }

    /// The first output whose extension `file` has (in any letter case).
    pub fn by_extension(file: &str) -> Result<&'static Output, UnknownOutput> {
        let ext = std::path::Path::new(file).extension().and_then(|e| e.to_str()).unwrap_or("");
        OUTPUTS
            .iter()
            .find(|o| !ext.is_empty() && o.extension().eq_ignore_ascii_case(ext))
            .ok_or_else(|| UnknownOutput(file.to_string()))
    }
}

/// A file name whose extension no output has.
#[derive(Debug, PartialEq, Eq)]
pub struct UnknownOutput(pub String);

impl fmt::Display for UnknownOutput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}` does not name an output type: end it in ", self.0)?;
        // Each extension once, at its first output (the one it picks).
        let extensions: Vec<&str> = OUTPUTS
            .iter()
            .enumerate()
            .filter(|(k, o)| OUTPUTS[..*k].iter().all(|p| !p.extension().eq_ignore_ascii_case(o.extension())))
            .map(|(_, o)| o.extension())
            .collect();
        for (k, extension) in extensions.iter().enumerate() {
            let separator = match k {
                0 => "",
                k if k + 1 == extensions.len() => " or ",
                _ => ", ",
            };
            write!(f, "{separator}.{extension}")?;
        }
        Ok(())
    }
}

impl std::error::Error for UnknownOutput {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_links_are_unique_and_every_name_has_an_extension() {
        for (k, a) in OUTPUTS.iter().enumerate() {
            assert!(!a.extension().is_empty(), "{}", a.name);
            for b in &OUTPUTS[k + 1..] {
                assert_ne!(a.name, b.name);
                assert_ne!(a.link, b.link);
            }
        }
    }

    #[test]
    fn outputs_by_extension() {
        assert_eq!(Output::by_extension("a.png").unwrap().name, "image.png");
        assert_eq!(Output::by_extension("dir/a.b.PPM").unwrap().name, "image.ppm");
        assert_eq!(Output::by_extension("solution.json").unwrap().name, "patches.json");
        // Two outputs are PNGs: the extension picks the first, the image.
        assert_eq!(Output::by_extension("a.PNG").unwrap().name, "image.png");
        for bad in ["a", "a.jpg", "png", "a.png.txt", ""] {
            assert_eq!(Output::by_extension(bad).err(), Some(UnknownOutput(bad.into())), "{bad}");
        }
        let message = UnknownOutput("a.jpg".into()).to_string();
        assert_eq!(message, "`a.jpg` does not name an output type: end it in .png, .ppm or .json");
    }
}
