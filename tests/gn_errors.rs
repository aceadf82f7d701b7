//! Every kind of script error, data-driven: the script, where the error must point (line
//! and column, 1-based) and words its message must contain.

mod common;

use common::solve::{base_with_line, errors, BASE};
use gnrad::gn::LineIndex;
use gnrad::scene::{Limits, Scene};

struct Case {
    name: &'static str,
    script: String,
    line: usize,
    column: usize,
    message: &'static str,
    help: Option<&'static str>,
}

fn case(name: &'static str, script: String, line: usize, column: usize, message: &'static str) -> Case {
    Case { name, script, line, column, message, help: None }
}

/// Every case, by kind of error.
fn cases() -> Vec<Case> {
    let mut v = syntax_cases();
    v.extend(name_cases());
    v.extend(value_cases());
    v.extend(kind_and_limit_cases());
    v
}

/// Commands, options, the number of values they take, numbers, braces and quotes.
fn syntax_cases() -> Vec<Case> {
    let mut v = vec![
        Case {
            help: Some("did you mean `gn_model`?"),
            ..case("unknown command", base_with_line(3, "gn_modle floor"), 3, 1, "unknown command `gn_modle`")
        },
        Case {
            help: Some("did you mean `reflect`?"),
            ..case(
                "unknown option",
                base_with_line(1, "gn_material white radiosity reflct 0.5 0.5 0.5"),
                1,
                29,
                "unknown option `reflct`",
            )
        },
        case("missing option", base_with_line(1, "gn_material white radiosity"), 1, 13, "needs the option `reflect"),
        case(
            "repeated option",
            base_with_line(5, "gn_camera cam eye 0 0 -2 lookat 0 0 0 eye 1 1 1"),
            5,
            39,
            "option `eye` given twice",
        ),
        case(
            "wrong arity: too few numbers",
            base_with_line(1, "gn_material white radiosity reflect 0.5 0.5"),
            1,
            44,
            "expects 3 numbers (R G B), found only 2",
        ),
        case(
            "wrong arity: list too long",
            base_with_line(1, "gn_material white radiosity reflect {0.5 0.5 0.5 0.5}"),
            1,
            37,
            "found a list of 4",
        ),
        case("wrong arity: set", base_with_line(1, "set x"), 1, 6, "`set` expects a value"),
        case("wrong arity: extra word after set", base_with_line(1, "set x 1 2"), 1, 9, "unexpected word `2`"),
        case(
            "not a number",
            base_with_line(1, "gn_material white radiosity reflect 0.5 abc 0.5"),
            1,
            41,
            "expected a number, found `abc`",
        ),
        case(
            "not a number inside a brace list",
            base_with_line(3, "gn_model floor recsurface {{0 0 0} {0 x 1} {1 0 0}} subdivide 2 2 material white"),
            3,
            39,
            "expected a number, found `x`",
        ),
        case(
            "not a whole number",
            base_with_line(3, "gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 2.5 2 material white"),
            3,
            63,
            "expected a whole number, found `2.5`",
        ),
        case(
            "negative count",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 shadows -1"),
            5,
            55,
            "whole number >= 0",
        ),
        case(
            "unbalanced braces",
            base_with_line(3, "gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0} subdivide 2 2 material white"),
            3,
            27,
            "unclosed `{`",
        ),
        case(
            "unbalanced quotes",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 output \"x.png"),
            5,
            54,
            "unclosed `\"`",
        ),
        case(
            "extra characters after close-brace",
            base_with_line(1, "gn_material white radiosity reflect {0.5 0.5 0.5}x"),
            1,
            50,
            "extra characters after close-brace",
        ),
    ];
    // Options after a missing value: the error is at the end of the command.
    v.push(case(
        "option without a value",
        base_with_line(6, "gn_render cam threshold"),
        6,
        24,
        "option `threshold` expects",
    ));
    v
}

/// Names used but not defined, defined twice, and the one `gn_render`.
fn name_cases() -> Vec<Case> {
    vec![
        Case {
            help: Some("did you mean `white`?"),
            ..case(
                "undefined material",
                base_with_line(3, "gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0}} material whte"),
                3,
                62,
                "undefined material `whte`",
            )
        },
        case("undefined camera", base_with_line(6, "gn_render camera2"), 6, 11, "undefined camera `camera2`"),
        case(
            "undefined variable",
            base_with_line(3, "gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide $n 2 material white"),
            3,
            63,
            "undefined variable `n`",
        ),
        case(
            "duplicate material",
            base_with_line(2, "gn_material white radiosity reflect 0 0 0 emission 1 1 1"),
            2,
            13,
            "material `white` is defined twice",
        ),
        case(
            "duplicate surface",
            base_with_line(4, "gn_model floor recsurface {{0 1 0} {1 1 0} {0 1 1}} material lamp"),
            4,
            10,
            "surface `floor` is defined twice",
        ),
        case(
            "duplicate camera",
            BASE.replace("gn_render cam", "gn_camera cam eye 0 0 1 view 0 0 1\ngn_render cam"),
            6,
            11,
            "camera `cam` is defined twice",
        ),
        case("second gn_render", format!("{BASE}gn_render cam\n"), 7, 1, "a scene has one `gn_render`"),
    ]
}

/// Values out of range, non-finite numbers, degenerate surfaces and a scene without light.
fn value_cases() -> Vec<Case> {
    vec![
        case(
            "reflect out of range",
            base_with_line(1, "gn_material white radiosity reflect 0.5 1.0 0.5"),
            1,
            37,
            "reflect must be in [0, 1)",
        ),
        case(
            "emission out of range",
            base_with_line(2, "gn_material lamp radiosity reflect 0 0 0 emission 1 -1 1"),
            2,
            51,
            "emission must be >= 0",
        ),
        case(
            "shadows out of range",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 shadows 5"),
            5,
            55,
            "0 to 4",
        ),
        case(
            "fov out of range",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 fov 180"),
            5,
            51,
            "fov must be between 0 and 180",
        ),
        case(
            "zero subdivision",
            base_with_line(3, "gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 0 2 material white"),
            3,
            63,
            "subdivide must be at least 1 1",
        ),
        case(
            "threshold out of range",
            base_with_line(6, "gn_render cam threshold 0"),
            6,
            25,
            "threshold is a fraction",
        ),
        case(
            "non-finite number",
            base_with_line(5, "gn_camera cam eye 0.5 inf -2 lookat 0.5 0.5 0"),
            5,
            23,
            "`inf` is not a finite number",
        ),
        case(
            "non-finite number: nan",
            base_with_line(1, "gn_material white radiosity reflect NaN 0.5 0.5"),
            1,
            37,
            "not a finite number",
        ),
        case(
            "non-finite number: overflow",
            base_with_line(5, "gn_camera cam eye 0.5 1e999 -2 lookat 0.5 0.5 0"),
            5,
            23,
            "not a finite number",
        ),
        case(
            "degenerate surface: collinear",
            base_with_line(3, "gn_model floor recsurface {{0 0 0} {1 1 1} {2 2 2}} material white"),
            3,
            27,
            "collinear",
        ),
        case(
            "degenerate surface: coincident",
            base_with_line(3, "gn_model floor recsurface {{0 0 0} {0 0 0} {1 0 0}} material white"),
            3,
            27,
            "coincide",
        ),
        case(
            "no emitter",
            base_with_line(2, "gn_material lamp radiosity reflect 0 0 0"),
            6,
            1,
            "no surface emits light",
        ),
        case("no gn_render", base_with_line(6, ""), 7, 1, "no `gn_render`"),
    ]
}

/// Unknown kinds of geometry, lighting and shading, camera and output settings, and the
/// limits on a scene's size.
fn kind_and_limit_cases() -> Vec<Case> {
    vec![
        case(
            "unknown geometry",
            base_with_line(3, "gn_model floor sphere 1 material white"),
            3,
            16,
            "unknown geometry `sphere`",
        ),
        case(
            "unknown lighting model",
            base_with_line(1, "gn_material white phong reflect 0.5 0.5 0.5"),
            1,
            19,
            "unknown lighting model `phong`",
        ),
        case(
            "unknown shading",
            base_with_line(1, "gn_material white radiosity reflect 0.5 0.5 0.5 shade phong"),
            1,
            55,
            "unknown shading `phong`",
        ),
        case(
            "lookat and view both",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 view 0 0 1"),
            5,
            52,
            "not both",
        ),
        case(
            "up parallel to view",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 up 0 0 1"),
            5,
            50,
            "up is parallel",
        ),
        case(
            "output is a label, not a path",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 output ../../etc/x.png"),
            5,
            54,
            "not a valid image label",
        ),
        case(
            "output of unknown type",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 output x.jpg"),
            5,
            54,
            "unknown image type",
        ),
        case(
            "command substitution",
            base_with_line(1, "gn_material white radiosity reflect [foo] 0.5 0.5"),
            1,
            37,
            "command substitution",
        ),
        case(
            "patch limit",
            base_with_line(
                3,
                "gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 100000 100000 material white",
            ),
            3,
            63,
            "over the limit of 1000000",
        ),
        case(
            "image size limit",
            base_with_line(5, "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0 size 100000 100000"),
            5,
            52,
            "over the limit",
        ),
    ]
}

/// The errors refusing `script` within the default limits.
fn errors_of(script: &str) -> Vec<(usize, usize, String, Option<String>)> {
    errors(script, &Limits::default())
}

#[test]
fn base_script_is_valid() {
    let scene = Scene::from_script(BASE, &Limits::default()).expect("BASE is a valid scene");
    assert_eq!(scene.patch_count(), 5);
}

#[test]
fn every_error_kind_names_its_line_column_and_problem() {
    let mut failures = Vec::new();
    for c in cases() {
        let errors = errors_of(&c.script);
        let found = errors.iter().any(|(line, column, message, help)| {
            *line == c.line
                && *column == c.column
                && message.contains(c.message)
                && c.help.is_none_or(|h| help.as_deref() == Some(h))
        });
        if !found {
            failures.push(format!("{}: expected {}:{} `{}`, got {:?}", c.name, c.line, c.column, c.message, errors));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn several_errors_are_reported_at_once() {
    let script =
        base_with_line(1, "gn_material white radiosity reflect 0.5 2 0.5").replace("material lamp\n", "material lmp\n");
    let errors = errors_of(&script);
    assert_eq!(errors.len(), 2, "{errors:?}");
    assert_eq!(errors[0].0, 1);
    assert_eq!(errors[1].0, 4);
}

#[test]
fn a_broken_material_does_not_cascade_into_undefined_errors() {
    let script = base_with_line(1, "gn_material white radiosity reflect 0.5 0.5 oops");
    let errors = errors_of(&script);
    assert_eq!(errors.len(), 1, "{errors:?}");
}

#[test]
fn rendered_errors_have_file_line_column_source_and_caret() {
    let script = base_with_line(1, "gn_material white radiosity reflct 0.5 0.5 0.5");
    let errors = Scene::from_script(&script, &Limits::default()).unwrap_err();
    let text = LineIndex::new(&script).render("room.gn", &errors[0]);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "room.gn:1:29: error: unknown option `reflct` for `gn_material`");
    assert_eq!(lines[2], "1 | gn_material white radiosity reflct 0.5 0.5 0.5");
    assert_eq!(lines[3], format!("  | {}^^^^^^", " ".repeat(28)));
}

#[test]
fn script_size_limit_is_checked_first() {
    let limits = Limits { max_script_bytes: 100, ..Limits::default() };
    let errors = Scene::from_script(BASE, &limits).unwrap_err();
    assert_eq!(errors.len(), 1);
    assert!(errors[0].message.contains("over the limit of 100 bytes"));
}

#[test]
fn surface_limit_is_enforced() {
    let limits = Limits { max_surfaces: 1, ..Limits::default() };
    let errors = Scene::from_script(BASE, &limits).unwrap_err();
    assert!(errors.iter().any(|e| e.message.contains("more than 1 surfaces")), "{errors:?}");
}

#[test]
fn exponential_variable_growth_is_refused() {
    let mut script = String::from("set a xxxxxxxxxxxxxxxx\n");
    for _ in 0..40 {
        script.push_str("set a $a$a\n");
    }
    script.push_str(BASE);
    let errors = errors_of(&script);
    assert!(errors.iter().any(|e| e.2.contains("too long after substitution")), "{errors:?}");
}
