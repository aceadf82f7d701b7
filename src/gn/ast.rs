//! The parse tree: what the script said, with where it said it. Values are typed
//! (numbers are numbers) but not yet checked for meaning; `scene` does that.

use super::diag::Span;

#[derive(Clone, Debug, PartialEq)]
pub struct Spanned<T> {
    pub value: T,
    pub span: Span,
}

pub type Vec3 = [f64; 3];

#[derive(Clone, Debug, PartialEq)]
pub struct Ast {
    pub decls: Vec<Decl>,
}

/// A declaration; each is boxed, so a long list of them costs little beyond what they hold.
#[derive(Clone, Debug, PartialEq)]
pub enum Decl {
    Material(Box<MaterialDecl>),
    Model(Box<ModelDecl>),
    Camera(Box<CameraDecl>),
    Render(Box<RenderDecl>),
    /// A command that had a syntax error after its name was read: keeping the name stops
    /// one error cascading into "undefined material" errors wherever it is used.
    Broken {
        command: &'static str,
        name: String,
    },
}

/// `gn_material NAME radiosity ...`
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialDecl {
    pub span: Span,
    pub name: Spanned<String>,
    pub reflect: Option<Spanned<Vec3>>,
    pub emission: Option<Spanned<Vec3>>,
    pub shade: Option<Spanned<String>>,
}

/// `gn_model NAME recsurface {P0 P1 P2} ...`
#[derive(Clone, Debug, PartialEq)]
pub struct ModelDecl {
    pub span: Span,
    pub name: Spanned<String>,
    pub points: Spanned<[Vec3; 3]>,
    pub subdivide: Option<Spanned<[u64; 2]>>,
    /// `elements M N`: each patch split into M x N receiving elements.
    pub elements: Option<Spanned<[u64; 2]>>,
    /// `receivers centres|vertices`: where elements receive light.
    pub receivers: Option<Spanned<String>>,
    pub material: Option<Spanned<String>>,
}

/// `gn_camera NAME ...`
#[derive(Clone, Debug, PartialEq)]
pub struct CameraDecl {
    pub span: Span,
    pub name: Spanned<String>,
    pub eye: Option<Spanned<Vec3>>,
    pub lookat: Option<Spanned<Vec3>>,
    pub view: Option<Spanned<Vec3>>,
    pub up: Option<Spanned<Vec3>>,
    pub fov: Option<Spanned<f64>>,
    pub size: Option<Spanned<[u64; 2]>>,
    pub output: Option<Spanned<String>>,
    pub iteration: Option<Spanned<u64>>,
    pub addambient: Option<Span>,
    pub shadows: Option<Spanned<u64>>,
    pub samples: Option<Spanned<u64>>,
    pub exposure: Option<Spanned<f64>>,
}

/// `gn_render CAMERA ...`
#[derive(Clone, Debug, PartialEq)]
pub struct RenderDecl {
    pub span: Span,
    pub camera: Spanned<String>,
    pub threshold: Option<Spanned<f64>>,
    pub maxshots: Option<Spanned<u64>>,
    /// `overshoot F`: each shot sends F times the unshot radiosity.
    pub overshoot: Option<Spanned<f64>>,
}
