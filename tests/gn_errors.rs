//! Every kind of script error, data-driven: the script, where the error must point (line
//! and column, 1-based) and words its message must contain.

mod common;

use common::solve::{base_with_line, errors, BASE};
use gnrad::gn::{LimitExceeded, LineCol, LineIndex};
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
    v.extend(mesh_cases());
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

/// `gn_render`'s adaptive-mesh options: `mesh`, `tolerance` and `budget`.
fn mesh_cases() -> Vec<Case> {
    let render = |text: &str| base_with_line(6, &format!("gn_render cam {text}"));
    vec![
        Case {
            help: Some("did you mean `fixed`?"),
            ..case("unknown mesh", render("mesh fixd"), 6, 20, "unknown mesh `fixd`: expected `adaptive` or `fixed`")
        },
        Case {
            help: Some("did you mean `tolerance`?"),
            ..case("misspelt tolerance", render("mesh adaptive toleranse 0.1"), 6, 29, "unknown option `toleranse`")
        },
        case(
            "tolerance zero",
            render("tolerance 0"),
            6,
            25,
            "tolerance is a fraction of a surface's mean radiosity, in (0, 1]; found 0",
        ),
        case("tolerance over 1", render("tolerance 1.5"), 6, 25, "in (0, 1]; found 1.5"),
        case("tolerance not a number", render("tolerance fine"), 6, 25, "expected a number, found `fine`"),
        case("budget zero", render("budget 0"), 6, 22, "budget must be at least 1 element"),
        case("budget negative", render("budget -5"), 6, 22, "expected a whole number >= 0, found `-5`"),
        case("budget fractional", render("budget 1.5"), 6, 22, "expected a whole number, found `1.5`"),
        case(
            "budget over the element limit",
            render("budget 2000001"),
            6,
            22,
            "a budget of 2000001 elements is over the limit of 2000000",
        ),
        case(
            "tolerance with mesh fixed",
            render("mesh fixed tolerance 0.1"),
            6,
            36,
            "`tolerance` applies only with mesh adaptive, and this render has `mesh fixed`",
        ),
        case(
            "budget with mesh fixed",
            render("budget 10 mesh fixed"),
            6,
            22,
            "`budget` applies only with mesh adaptive, and this render has `mesh fixed`",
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

#[test]
fn a_budget_over_the_element_limit_names_max_elements_at_the_option() {
    let limits = Limits { max_elements: 5000, ..Limits::default() };
    let script = base_with_line(6, "gn_render cam budget 5001");
    let errors = Scene::from_script(&script, &limits).unwrap_err();
    assert_eq!(errors.len(), 1, "{errors:?}");
    let e = &errors[0];
    assert_eq!(e.limit, Some(LimitExceeded { name: "max_elements", value: 5000 }));
    assert_eq!(LineIndex::new(&script).line_col(e.span.start), LineCol { line: 6, column: 22 });
    assert_eq!(e.message, "a budget of 5001 elements is over the limit of 5000");
    // A budget at the limit is accepted; no budget is the limit.
    let at = Scene::from_script(&base_with_line(6, "gn_render cam budget 5000"), &limits).unwrap();
    assert_eq!(at.solve.budget, 5000);
    assert_eq!(Scene::from_script(BASE, &limits).unwrap().solve.budget, 5000);
    // Whatever the configured limit, the mesh numbers at most 2^29 elements.
    let unbounded = Limits { max_elements: u64::MAX, ..Limits::default() };
    assert_eq!(Scene::from_script(BASE, &unbounded).unwrap().solve.budget, 1 << 29);
    let over = base_with_line(6, &format!("gn_render cam budget {}", (1u64 << 29) + 1));
    let errors = Scene::from_script(&over, &unbounded).unwrap_err();
    assert_eq!(errors[0].limit, Some(LimitExceeded { name: "max_elements", value: 1 << 29 }));
}

#[test]
fn options_for_the_adaptive_mesh_with_mesh_fixed_are_each_reported() {
    let errors = errors_of(&base_with_line(6, "gn_render cam tolerance 0.1 mesh fixed budget 10"));
    let at: Vec<(usize, usize)> = errors.iter().map(|e| (e.0, e.1)).collect();
    assert_eq!(at, [(6, 25), (6, 47)], "{errors:?}");
    assert!(errors.iter().all(|e| e.2.contains("only with mesh adaptive")), "{errors:?}");
    assert_eq!(errors[0].3.as_deref(), Some("drop `tolerance`, or use `mesh adaptive`"));
}
