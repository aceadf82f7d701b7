//! Property test: arbitrary text and mutated scenes never panic the parser or the
//! validator, and always give either a scene or errors with positions inside the input.

mod common;

use common::solve::shipped_scene;
use gnrad::gn::LineIndex;
use gnrad::scene::{Limits, Scene};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Pieces that exercise every lexer and parser path.
const TOKENS: &[&str] = &[
    "{",
    "}",
    "\"",
    "\\",
    "\\\n",
    "$",
    "${",
    ";",
    "#",
    "\n",
    " ",
    "\t",
    "[",
    "]",
    "-",
    "0",
    "1",
    "2.5",
    "-3",
    "1e999",
    "nan",
    "inf",
    "x",
    "é",
    "set",
    "gn_material",
    "gn_model",
    "gn_camera",
    "gn_render",
    "radiosity",
    "recsurface",
    "reflect",
    "emission",
    "shade",
    "gouraud",
    "subdivide",
    "material",
    "eye",
    "lookat",
    "view",
    "up",
    "fov",
    "size",
    "output",
    "iteration",
    "addambient",
    "shadows",
    "samples",
    "exposure",
    "threshold",
    "maxshots",
    "$a",
    "{0 0 0}",
    "99999999999999999999",
    "\r\n",
];

fn check(src: &str, limits: &Limits) {
    match Scene::from_script(src, limits) {
        Ok(scene) => assert!(scene.patch_count() <= limits.max_patches),
        Err(errors) => {
            assert!(!errors.is_empty());
            let lines = LineIndex::new(src);
            for e in &errors {
                assert!(
                    e.span.start <= e.span.end && e.span.end <= src.len(),
                    "span {:?} outside {} bytes",
                    e.span,
                    src.len()
                );
                // Rendering must not panic either, whatever the span.
                let text = lines.render("fuzz.gn", e);
                assert!(text.starts_with("fuzz.gn:"));
            }
        }
    }
}

/// Checks `runs` scripts made by `script` from a generator seeded with `seed`.
fn fuzz(seed: u64, runs: usize, limits: &Limits, mut script: impl FnMut(&mut Rng) -> String) {
    let mut rng = Rng(seed);
    for _ in 0..runs {
        check(&script(&mut rng), limits);
    }
}

#[test]
fn random_token_soup_never_panics() {
    fuzz(0x2545_f491_4f6c_dd1d, 3000, &Limits::default(), |rng| {
        let n = rng.below(60);
        let tokens: Vec<&str> = (0..n).map(|_| TOKENS[rng.below(TOKENS.len())]).collect();
        tokens.join(if rng.below(2) == 0 { " " } else { "" })
    });
}

#[test]
fn random_characters_never_panic() {
    fuzz(0x9e37_79b9_7f4a_7c15, 3000, &Limits::default(), |rng| {
        let n = rng.below(200);
        (0..n).filter_map(|_| char::from_u32(rng.below(0x500) as u32)).collect()
    });
}

#[test]
fn mutated_scenes_never_panic() {
    let limits = Limits { max_patches: 20_000, ..Limits::default() };
    let base = shipped_scene("cornell.gn");
    fuzz(0xdead_beef_cafe_f00d, 1500, &limits, |rng| {
        let mut src: Vec<char> = base.chars().collect();
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(src.len());
            match rng.below(4) {
                0 => {
                    let len = rng.below(20).min(src.len() - at);
                    src.drain(at..at + len);
                }
                1 => src.splice(at..at, TOKENS[rng.below(TOKENS.len())].chars()).for_each(drop),
                2 => {
                    let from = rng.below(src.len());
                    let len = rng.below(30).min(src.len() - from);
                    let piece: Vec<char> = src[from..from + len].to_vec();
                    src.splice(at..at, piece).for_each(drop);
                }
                _ => {
                    if let Some(c) = char::from_u32(rng.below(128) as u32) {
                        src[at] = c;
                    }
                }
            }
            if src.is_empty() {
                break;
            }
        }
        src.into_iter().collect()
    });
}
