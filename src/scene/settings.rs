//! `gn_render`'s options -> `SolveSettings`: the stopping rule, overshooting, and the
//! adaptive mesh's mode, tolerance and element budget (bounded by `Limits::max_elements`).

use super::validate::{unknown_choice, MAX_ELEMENTS};
use super::{Limits, MeshMode, SolveSettings};
use crate::gn::ast::RenderDecl;
use crate::gn::Diagnostic;

/// The solve settings `r` asks for (with 4 shadow rays: the camera sets them), or its errors.
pub fn solve_settings(r: &RenderDecl, limits: &Limits) -> Result<SolveSettings, Vec<Diagnostic>> {
    let mut errors = Vec::new();
    let threshold = r.threshold().map_or(0.1, |t| t.value);
    if let Some(t) = r.threshold() {
        if !(t.value > 0.0 && t.value <= 1.0) {
            errors.push(Diagnostic::new(
                t.span,
                format!("threshold is a fraction of the emitted power, in (0, 1]; found {}", t.value),
            ));
        }
    }
    if let Some(m) = r.maxshots() {
        if m.value == 0 {
            errors.push(Diagnostic::new(m.span, "maxshots must be at least 1"));
        }
    }
    if let Some(o) = r.overshoot() {
        if !(1.0..=1.9).contains(&o.value) {
            errors.push(
                Diagnostic::new(
                    o.span,
                    format!("overshoot is a factor on each shot, from 1 to 1.9; found {}", o.value),
                )
                .with_help("1 is classic progressive refinement; 1.2 needs about 40% fewer shots"),
            );
        }
    }
    let (mesh, tolerance, budget) = mesh_settings(r, limits.max_elements.min(MAX_ELEMENTS), &mut errors);
    if !errors.is_empty() {
        return Err(errors);
    }
    Ok(SolveSettings {
        threshold,
        max_shots: r.maxshots().map(|m| m.value),
        shadow_rays: 4,
        relaxation: r.overshoot().map_or(SolveSettings::default_relaxation(mesh), |o| o.value),
        mesh,
        tolerance,
        budget,
    })
}

/// `mesh`, `tolerance` and `budget`. `max_elements` is the element limit in force (the
/// configured one, capped by what the mesh can number): a budget over it is refused, and
/// no budget means the limit.
fn mesh_settings(r: &RenderDecl, max_elements: u64, errors: &mut Vec<Diagnostic>) -> (MeshMode, f64, u64) {
    let mesh = match r.mesh().map(|m| m.value) {
        None | Some("adaptive") => MeshMode::Adaptive,
        Some("fixed") => MeshMode::Fixed,
        Some(other) => {
            let span = r.mesh().map_or(r.span, |m| m.span);
            errors.push(unknown_choice(span, "mesh", other, ["adaptive", "fixed"]));
            MeshMode::Adaptive
        }
    };
    if let Some(t) = r.tolerance() {
        if !(t.value > 0.0 && t.value <= 1.0) {
            errors.push(
                Diagnostic::new(
                    t.span,
                    format!("tolerance is a fraction of a surface's mean radiosity, in (0, 1]; found {}", t.value),
                )
                .with_help("elements are refined where their light bends by more than this share of their surface's mean; the default is 0.5"),
            );
        }
    }
    if let Some(b) = r.budget() {
        if b.value == 0 {
            errors.push(Diagnostic::new(b.span, "budget must be at least 1 element"));
        } else if b.value > max_elements {
            errors.push(
                Diagnostic::new(
                    b.span,
                    format!("a budget of {} elements is over the limit of {max_elements}", b.value),
                )
                .with_help("give a smaller budget, or raise the element limit")
                .with_limit("max_elements", max_elements),
            );
        }
    }
    if r.mesh().is_some_and(|m| m.value == "fixed") {
        let given = [("tolerance", r.tolerance().map(|t| t.span)), ("budget", r.budget().map(|b| b.span))];
        for (option, span) in given {
            if let Some(span) = span {
                errors.push(
                    Diagnostic::new(
                        span,
                        format!("`{option}` applies only with mesh adaptive, and this render has `mesh fixed`"),
                    )
                    .with_help(format!("drop `{option}`, or use `mesh adaptive`")),
                );
            }
        }
    }
    let tolerance = r.tolerance().map_or(SolveSettings::DEFAULT_TOLERANCE, |t| t.value);
    let budget = r.budget().map_or(max_elements, |b| b.value);
    (mesh, tolerance, budget)
}
