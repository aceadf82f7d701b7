//! The layers run one way: a module of `src/` may use only the layers below its own.
//! This reads every `src/**/*.rs`, collects the top-level modules it reaches through
//! `crate::` paths (in `use` lines, in paths in code and in doc links alike, `crate::{a,
//! b}` groups included) and through `super::` paths that climb out of its module, and
//! fails on any that is not in a lower layer than its own. It also holds that only the
//! wire layers (`export`, `service`) serialise their types.

use std::path::{Path, PathBuf};

/// The layers, lowest first. A module may use the modules of lower layers only: not
/// those of its own layer (they are independent of one another), nor higher ones.
const LAYERS: &[&[&str]] = &[
    // The language and the geometry: no other module.
    &["gn", "geom"],
    // Validated scenes, from the language.
    &["scene"],
    // Patches and elements of a scene's surfaces.
    &["mesh"],
    // The solver and the renderer each take a mesh; neither knows the other (the
    // renderer draws plain radiosity slices).
    &["solve", "render"],
    // Solutions in exchange formats.
    &["export"],
    // One run of a scene (solve, frames, image, exports); and the job store, which
    // needs nothing but its own types and the job state machine inside it.
    &["pipeline", "store"],
    // The HTTP service: workers run the pipeline, jobs live in the store.
    &["service"],
    // The command line, over everything.
    &["cli"],
];

/// The crate root's files, which declare the modules and use none of them.
const ROOT_FILES: &[&str] = &["lib.rs", "main.rs"];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|layer| layer.contains(&module))
}

/// The module path of a file below `src/`: `store/sqlite.rs` is `[store, sqlite]`,
/// `store/mod.rs` is `[store]`, `pipeline.rs` is `[pipeline]`.
fn module_path(relative: &Path) -> Vec<String> {
    let mut parts: Vec<String> = relative.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    if let Some(last) = parts.pop() {
        let stem = last.strip_suffix(".rs").unwrap_or(&last).to_string();
        if stem != "mod" {
            parts.push(stem);
        }
    }
    parts
}

fn is_ident_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The identifier at the start of `text`.
fn ident(text: &str) -> &str {
    let end = text.find(|c: char| !is_ident_char(c)).unwrap_or(text.len());
    &text[..end]
}

/// The first path segment of each item of the `{...}` group `text` opens (`text` starts
/// just after the `{`): `solve::Solver, render::{a, b}, self}` gives solve, render, self.
fn group_heads(text: &str) -> Vec<String> {
    let mut heads = Vec::new();
    let mut depth = 0usize;
    let mut at_item_start = true;
    for (i, c) in text.char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => break,
            '}' => depth -= 1,
            ',' if depth == 0 => at_item_start = true,
            c if c.is_whitespace() => {}
            _ if at_item_start && depth == 0 => {
                heads.push(ident(&text[i..]).to_string());
                at_item_start = false;
            }
            _ => {}
        }
    }
    heads
}

/// The top-level modules `source` (the file of module `path`) reaches, with their line
/// numbers: through `crate::` paths, and through `super::` paths that climb to the
/// crate root (counted from the file's module, so one written inside an inline module
/// is taken to climb one level more than it does: it may be reported, never missed).
fn reached(source: &str, path: &[String]) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut line_start = 0;
    for (number, raw) in source.split_inclusive('\n').enumerate() {
        let line = raw.trim_end_matches(['\n', '\r']);
        // A `{...}` group may run on over the next lines: its heads are read from here on.
        let from_line = &source[line_start..];
        line_start += raw.len();
        let mut rest = line;
        let mut offset = 0;
        while let Some(found) = rest.find("crate::").into_iter().chain(rest.find("super::")).min() {
            let start = offset + found;
            let before = line[..start].chars().next_back();
            let after_word = |len: usize| &line[start + len..];
            let mut advance = found + 7;
            if before.is_some_and(|c| is_ident_char(c) || c == ':') {
                // Part of a longer word or path (`mycrate::`, `super::super::` counted once).
            } else if line[start..].starts_with("crate::") {
                let tail = after_word(7);
                let heads =
                    if tail.starts_with('{') { group_heads(&from_line[start + 8..]) } else { vec![ident(tail).into()] };
                out.extend(heads.into_iter().map(|h| (number + 1, h)));
            } else {
                let mut climbs = 0;
                let mut tail = &line[start..];
                while let Some(t) = tail.strip_prefix("super::") {
                    climbs += 1;
                    tail = t;
                }
                advance = found + 7 * climbs;
                if climbs >= path.len() {
                    let heads = if tail.starts_with('{') {
                        group_heads(&from_line[line.len() - tail.len() + 1..])
                    } else {
                        vec![ident(tail).into()]
                    };
                    out.extend(heads.into_iter().filter(|h| layer_of(h).is_some()).map(|h| (number + 1, h)));
                }
            }
            offset += advance;
            rest = &line[offset..];
        }
    }
    out
}

/// Every import against the layer order in `source`, the file `name` of module `path`.
fn violations_in(name: &str, path: &[String], source: &str) -> Vec<String> {
    let Some(module) = path.first() else { return Vec::new() };
    let Some(own) = layer_of(module) else {
        return vec![format!("{name}: module `{module}` has no layer in tests/layers.rs's LAYERS")];
    };
    reached(source, path)
        .into_iter()
        .filter(|(_, target)| target != module && target != "self" && target != "super")
        .filter_map(|(line, target)| match layer_of(&target) {
            Some(layer) if layer < own => None,
            Some(layer) => Some(format!(
                "{name}:{line}: `{module}` (layer {own}) uses `{target}` (layer {layer}): only lower layers may be used"
            )),
            None => Some(format!("{name}:{line}: `{module}` uses `{target}`, which has no layer in LAYERS")),
        })
        .collect()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(dir).expect("src/ is readable").map(|e| e.expect("a directory entry").path()).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn every_import_runs_down_the_layers() {
    let src = src_dir();
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut violations = Vec::new();
    for file in &files {
        let relative = file.strip_prefix(&src).expect("below src/");
        if ROOT_FILES.iter().any(|root| relative == Path::new(root)) {
            continue;
        }
        let source = std::fs::read_to_string(file).expect("a readable source file");
        let name = format!("src/{}", relative.display());
        violations.extend(violations_in(&name, &module_path(relative), &source));
    }
    assert!(files.len() > 20, "found only {} files in {}", files.len(), src.display());
    assert!(violations.is_empty(), "imports against the layer order:\n{}", violations.join("\n"));
}

/// The modules whose types go on the wire; no other type is serialised.
const WIRE_MODULES: &[&str] = &["export", "service"];

#[test]
fn only_the_wire_layers_serialise() {
    let src = src_dir();
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let serialised: Vec<String> = files
        .iter()
        .filter(|file| {
            let module = module_path(file.strip_prefix(&src).expect("below src/"));
            module.first().is_some_and(|m| !WIRE_MODULES.contains(&m.as_str()))
        })
        .flat_map(|file| {
            let source = std::fs::read_to_string(file).expect("a readable source file");
            let name = file.strip_prefix(&src).expect("below src/").display().to_string();
            source
                .lines()
                .enumerate()
                .filter(|(_, line)| line.contains("Serialize"))
                .map(|(k, line)| format!("src/{name}:{}: {}", k + 1, line.trim()))
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(serialised.is_empty(), "domain types serialised outside {WIRE_MODULES:?}:\n{}", serialised.join("\n"));
}

#[test]
fn every_module_has_one_layer_and_every_layer_names_modules() {
    let mut modules: Vec<String> = std::fs::read_dir(src_dir())
        .expect("src/ is readable")
        .map(|e| e.expect("a directory entry").file_name().to_string_lossy().into_owned())
        .filter(|name| !ROOT_FILES.contains(&name.as_str()))
        .map(|name| name.strip_suffix(".rs").unwrap_or(&name).to_string())
        .collect();
    modules.sort();
    let mut listed: Vec<String> = LAYERS.iter().flat_map(|layer| layer.iter().map(|m| m.to_string())).collect();
    listed.sort();
    assert_eq!(modules, listed, "the modules of src/ and those LAYERS names");
}

#[test]
fn imports_up_or_across_the_layers_are_caught() {
    let path = |p: &str| module_path(Path::new(p));
    let check = |file: &str, source: &str| violations_in(file, &path(file), source);
    // Up: the store using the service, the renderer the solver (in a group).
    assert_eq!(check("store/sqlite.rs", "use crate::service::state::{transition, Event};\n").len(), 1);
    assert_eq!(check("render/frames.rs", "use crate::{mesh::Mesh, solve::{Cancel, Solver}};\n").len(), 1);
    // A group rustfmt wraps over several lines.
    assert_eq!(check("render/frames.rs", "use crate::{\n    mesh::Mesh,\n    solve::{Cancel, Solver},\n};\n").len(), 1);
    assert_eq!(check("store/mod.rs", "use super::{\n    rows::Row,\n    service::Config,\n};\n").len(), 1);
    // Across: siblings in one layer.
    assert_eq!(check("solve/mod.rs", "fn f(r: &crate::render::Renderer) {}\n").len(), 1);
    // Through `super::` out of the module, and in a doc link.
    assert_eq!(check("store/mod.rs", "use super::service::Config;\n").len(), 1);
    assert_eq!(check("store/sqlite.rs", "use super::super::cli;\n").len(), 1);
    assert_eq!(check("mesh/mod.rs", "/// See [`Solution`](crate::solve::Solution).\n").len(), 1);
    // Down, within the module, and relative paths that stay inside it are fine.
    let fine = "use crate::geom::Ray;\nuse crate::render::Image;\nuse super::jobs::Jobs;\nuse super::super::state;\n\
                use crate::service::wire::JobJson;\nlet x = mycrate::service::f();\n";
    assert_eq!(check("service/worker.rs", fine), Vec::<String>::new());
    assert_eq!(check("pipeline/mod.rs", "use crate::{export::PatchesJson, render::Frames, solve::Solver};\n").len(), 0);
    // A module the table does not know.
    assert_eq!(check("newthing/mod.rs", "").len(), 1);
}

#[test]
fn module_paths_follow_the_file_layout() {
    assert_eq!(module_path(Path::new("store/sqlite.rs")), ["store", "sqlite"]);
    assert_eq!(module_path(Path::new("store/mod.rs")), ["store"]);
    assert_eq!(module_path(Path::new("pipeline.rs")), ["pipeline"]);
}
