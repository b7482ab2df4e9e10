//! Figures of a campaign's table: for Monte Carlo draws of the controllers' link
//! parameters, how often each law converges against the size of the perturbation, and
//! the distribution of its tracking error.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::figures::{self, FigureError, Panel, Series, SeriesLabelPosition};
use crate::experiment::store::column;
use crate::log::table::Cell;

/// The default largest final |q̃1| of a converged run, rad: the sampling study's default
/// tolerance (every law ends below 1e-4 on the nominal model). With errors in the
/// controllers' model no law ends there (their tracking error is then bounded, not
/// zero), so a campaign states its own (`[output] converged_final_error`).
pub const CONVERGED_FINAL_ERROR: f64 = 1e-3;

/// Bins of the perturbation size in the convergence figure.
const BINS: usize = 6;

fn text(cell: &Cell) -> &str {
    match cell {
        Cell::Text(s) | Cell::OptionalText(Some(s)) => s,
        _ => "",
    }
}

fn value(cell: &Cell) -> Option<f64> {
    match cell {
        Cell::Number(x) | Cell::OptionalNumber(Some(x)) => Some(*x),
        _ => None,
    }
}

/// One run's row as the figures read it.
struct Point<'a> {
    panel: String,
    controller: &'a str,
    size: f64,
    converged: bool,
    rms: f64,
}

/// The figures of `rows` (a campaign table's rows) written into `out`: none unless the
/// campaign drew link-parameter errors. A run converged when it completed with a final
/// |q̃1| below `converged` (rad). Of a lockstep campaign (`engines = both`) the MuJoCo
/// rows count.
pub fn figures(
    rows: &[Vec<Cell>],
    out: &Path,
    name: &str,
    converged: f64,
) -> Result<Vec<PathBuf>, FigureError> {
    let [
        model,
        set,
        controller,
        size,
        engines,
        engine,
        status,
        final_error,
        rms,
    ] = [
        "model",
        "stiffness_set",
        "controller",
        "link_error_max",
        "engines",
        "engine",
        "status",
        "final_error",
        "rms_error",
    ]
    .map(column);
    let models: std::collections::BTreeSet<&str> = rows.iter().map(|r| text(&r[model])).collect();
    let points: Vec<Point> = rows
        .iter()
        .filter(|r| !(text(&r[engines]) == "both" && text(&r[engine]) == "analytic"))
        .filter_map(|r| {
            Some(Point {
                panel: match models.len() {
                    1 => format!("K = {}", text(&r[set])),
                    _ => format!("{}, K = {}", text(&r[model]), text(&r[set])),
                },
                controller: text(&r[controller]),
                size: value(&r[size])?,
                converged: text(&r[status]) == "completed"
                    && value(&r[final_error]).is_some_and(|e| e < converged),
                rms: match text(&r[status]) {
                    "completed" => value(&r[rms]).unwrap_or(f64::INFINITY),
                    _ => f64::INFINITY,
                },
            })
        })
        .collect();
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let mut panels: BTreeMap<&str, BTreeMap<&str, Vec<&Point>>> = BTreeMap::new();
    for p in &points {
        panels
            .entry(p.panel.as_str())
            .or_default()
            .entry(p.controller)
            .or_default()
            .push(p);
    }
    let largest = points.iter().map(|p| p.size).fold(0.0, f64::max).max(1e-12);
    let width = largest / BINS as f64;
    let order: Vec<&str> = {
        let mut seen = Vec::new();
        for p in &points {
            if !seen.contains(&p.controller) {
                seen.push(p.controller);
            }
        }
        seen
    };
    let color = |c: &str| order.iter().position(|o| *o == c).unwrap_or(0) % figures::PALETTE.len();
    let convergence: Vec<Panel> = panels
        .iter()
        .map(|(title, laws)| Panel {
            title: title.to_string(),
            x_label: "largest |link error| of the draw".into(),
            y_label: "fraction converged".into(),
            log_x: false,
            log_y: false,
            series: laws
                .iter()
                .map(|(law, runs)| Series {
                    label: law.to_string(),
                    points: (0..BINS)
                        .filter_map(|b| {
                            let (lo, hi) = (b as f64 * width, (b + 1) as f64 * width);
                            let bin: Vec<_> = runs
                                .iter()
                                .filter(|p| p.size >= lo && (p.size < hi || b == BINS - 1))
                                .collect();
                            (!bin.is_empty()).then(|| {
                                let converged = bin.iter().filter(|p| p.converged).count();
                                (0.5 * (lo + hi), converged as f64 / bin.len() as f64)
                            })
                        })
                        .collect(),
                    color: color(law),
                    dashed: false,
                })
                .collect(),
            legend: Some(SeriesLabelPosition::LowerLeft),
        })
        .collect();
    let distribution: Vec<Panel> = panels
        .iter()
        .map(|(title, laws)| Panel {
            title: format!("{title}: completed runs (a diverged one never counts)"),
            x_label: "rms |q1 − q1d|, rad".into(),
            y_label: "fraction of runs at or below".into(),
            log_x: true,
            log_y: false,
            series: laws
                .iter()
                .map(|(law, runs)| {
                    let mut rms: Vec<f64> = runs
                        .iter()
                        .map(|p| p.rms)
                        .filter(|r| r.is_finite())
                        .collect();
                    rms.sort_by(f64::total_cmp);
                    Series {
                        label: law.to_string(),
                        points: rms
                            .iter()
                            .enumerate()
                            .map(|(i, &r)| (r, (i + 1) as f64 / runs.len() as f64))
                            .collect(),
                        color: color(law),
                        dashed: false,
                    }
                })
                .collect(),
            legend: Some(SeriesLabelPosition::UpperLeft),
        })
        .collect();
    let columns = panels.len().min(2);
    let rows_of_panels = panels.len().div_ceil(columns) as u32;
    let size = (700 * columns as u32, 60 + 460 * rows_of_panels);
    let converge_path = out.join(format!("{name}-convergence.png"));
    figures::grid(
        &converge_path,
        &format!(
            "{name}: fraction of runs ending with |q1 − q1d| < {converged} rad, against the perturbation"
        ),
        &convergence,
        columns,
        size,
    )?;
    let rms_path = out.join(format!("{name}-rms.png"));
    figures::grid(
        &rms_path,
        &format!("{name}: distribution of the rms tracking error over the draws"),
        &distribution,
        columns,
        size,
    )?;
    Ok(vec![converge_path, rms_path])
}
