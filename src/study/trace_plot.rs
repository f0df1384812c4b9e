//! `pegrl trace --plot`: one episode of `trace.rs` as one figure (plotters, PNG).
//!
//! Top row: the tip's path seen from above, whole and zoomed on the hole, with the true hole,
//! the given (offset) goal and the clearance circle (where the peg's axis must be for it to
//! enter). Below: the tip's height and the contact force over time with the force limit, and
//! the gains the policy set, Kp_x on the motion-controlled axes (x, y) and Kp_f on the
//! force-controlled one (z). The outcome is marked on every panel.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::config::TaskConfig;
use crate::env::Outcome;
use crate::error::Result;
use crate::study::plots::{fonts, plot_error};
use crate::study::trace::TraceRow;

/// What the figure needs besides the rows (lengths in m, forces in N).
#[derive(Debug, Clone)]
pub struct TracePlotInfo {
    pub title: String,
    pub hole_radius: f64,
    pub peg_radius: f64,
    pub force_limit: f64,
    pub success_depth: f64,
    pub kp_x_max: f64,
    pub kp_f_max: f64,
}

impl TracePlotInfo {
    pub fn new(title: String, task: &TaskConfig) -> Self {
        Self {
            title,
            hole_radius: task.hole_radius(),
            peg_radius: 0.5 * task.peg.diameter,
            force_limit: task.reward.force_limit,
            success_depth: task.reward.success_depth,
            kp_x_max: task.controller.kp_x[1],
            kp_f_max: task.controller.kp_f[1],
        }
    }

    /// Radius of the circle the peg's axis must be inside to enter (m).
    fn clearance(&self) -> f64 {
        self.hole_radius - self.peg_radius
    }
}

const PATH: RGBColor = RGBColor(31, 119, 180);
const HOLE: RGBColor = RGBColor(90, 90, 90);
const GOAL: RGBColor = RGBColor(30, 160, 50);
const LIMIT: RGBColor = RGBColor(214, 39, 40);
const SECOND: RGBColor = RGBColor(255, 127, 14);
const THIRD: RGBColor = RGBColor(148, 103, 189);
const WIDTH: u32 = 1200;
const HEIGHT: u32 = 1300;
/// Half-width of the zoomed top view (mm).
const ZOOM_MM: f64 = 3.0;

fn outcome_style(outcome: Option<Outcome>) -> (&'static str, RGBColor) {
    match outcome {
        Some(Outcome::Success) => ("inserted", RGBColor(44, 160, 44)),
        Some(Outcome::Collision) => ("collision", LIMIT),
        Some(Outcome::Timeout) => ("time limit", SECOND),
        Some(Outcome::Unstable) => ("unstable", LIMIT),
        None => ("not finished", HOLE),
    }
}

/// Points of a circle of `r` mm around (`cx`, `cy`) mm.
fn circle(cx: f64, cy: f64, r: f64) -> Vec<(f64, f64)> {
    (0..=96)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 96.0;
            (cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

/// Draw the figure of `rows` into the PNG at `path`.
pub fn plot_trace(path: &Path, rows: &[TraceRow], info: &TracePlotInfo) -> Result<()> {
    let e = |x: DrawingAreaErrorKind<_>| plot_error(path, x);
    let Some(last) = rows.last() else {
        return Err(crate::error::Error::Invalid(format!(
            "cannot draw {}: the episode has no steps",
            path.display()
        )));
    };
    fonts();
    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (label, colour) = outcome_style(last.outcome);
    let title = format!("{}: {label} at step {}", info.title, last.step);
    let (head, body) = root.split_vertically(50);
    head.draw(&Text::new(
        title,
        (20, 12),
        ("sans-serif", 26).into_font().color(&colour),
    ))
    .map_err(e)?;
    let (top, bottom) = body.split_vertically(WIDTH / 2);
    let (whole, zoom) = top.split_horizontally(WIDTH / 2);
    let lower = bottom.split_evenly((2, 2));
    top_view(path, &whole, rows, info, None)?;
    top_view(path, &zoom, rows, info, Some(ZOOM_MM))?;
    height_panel(path, &lower[0], rows, info)?;
    force_panel(path, &lower[1], rows, info)?;
    gain_panel(path, &lower[2], rows, info, false)?;
    gain_panel(path, &lower[3], rows, info, true)?;
    root.present().map_err(e)?;
    Ok(())
}

/// The tip's path from above (mm, task frame: the true hole at the origin). `zoom`: the
/// half-width around the hole; `None` fits the whole path.
fn top_view(
    path: &Path,
    area: &DrawingArea<BitMapBackend, Shift>,
    rows: &[TraceRow],
    info: &TracePlotInfo,
    zoom: Option<f64>,
) -> Result<()> {
    let e = |x: DrawingAreaErrorKind<_>| plot_error(path, x);
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.tip.x * 1e3, r.tip.y * 1e3))
        .collect();
    let hole_mm = info.hole_radius * 1e3;
    let (cx, cy, half) = view_window(&pts, hole_mm, zoom);
    let caption = match zoom {
        Some(h) => format!("from above, ±{h:.0} mm around the hole"),
        None => "tip path from above (mm)".to_string(),
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("x (mm)")
        .y_desc("y (mm)")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    let goal = rows[0].goal;
    let (gx, gy) = (goal.x * 1e3, goal.y * 1e3);
    let clear_mm = info.clearance() * 1e3;
    let circles: [Outline; 2] = [
        (
            circle(0.0, 0.0, hole_mm),
            HOLE.stroke_width(2),
            format!("hole edge (r {hole_mm:.2} mm)"),
        ),
        (
            circle(0.0, 0.0, clear_mm),
            GOAL.stroke_width(2),
            format!("clearance: axis within {clear_mm:.2} mm of the hole's"),
        ),
    ];
    for (line, style, name) in circles {
        chart
            .draw_series(LineSeries::new(line, style))
            .map_err(e)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
    }
    // Plotters pins points outside the axes to the border: draw only what lies inside.
    let inside = |&(x, y): &(f64, f64)| (x - cx).abs() <= half && (y - cy).abs() <= half;
    draw_tip_path(path, &mut chart, runs_inside(&pts, inside))?;
    let offset = (gx * gx + gy * gy).sqrt();
    chart
        .draw_series(std::iter::once(Cross::new(
            (gx, gy),
            7,
            GOAL.stroke_width(3),
        )))
        .map_err(e)?
        .label(format!("given goal ({offset:.2} mm off)"))
        .legend(|(x, y)| Cross::new((x + 9, y), 5, GOAL.stroke_width(2)));
    let first = pts.first().copied().filter(inside);
    let last = pts.last().copied().filter(inside);
    end_markers(path, &mut chart, first, last, rows)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    Ok(())
}

/// The centre and half-width of the top view (mm): `zoom` around the hole, or the whole
/// path and the hole.
fn view_window(pts: &[(f64, f64)], hole_mm: f64, zoom: Option<f64>) -> (f64, f64, f64) {
    match zoom {
        Some(h) => (0.0, 0.0, h),
        None => {
            let (mut lo, mut hi) = ((-hole_mm, -hole_mm), (hole_mm, hole_mm));
            for &(x, y) in pts {
                lo = (lo.0.min(x), lo.1.min(y));
                hi = (hi.0.max(x), hi.1.max(y));
            }
            let half = 0.55 * (hi.0 - lo.0).max(hi.1 - lo.1);
            (0.5 * (lo.0 + hi.0), 0.5 * (lo.1 + hi.1), half)
        }
    }
}

/// The tip's path, run by run (the parts inside the view), with a dot per step.
fn draw_tip_path<'a, 'b: 'a>(
    path: &Path,
    chart: &mut Chart2d<'a, 'b>,
    runs: Vec<Vec<(f64, f64)>>,
) -> Result<()> {
    let e = |x: DrawingAreaErrorKind<_>| plot_error(path, x);
    let style = PATH.stroke_width(2);
    for (k, run) in runs.into_iter().enumerate() {
        let drawn = chart
            .draw_series(LineSeries::new(run.clone(), style))
            .map_err(e)?;
        if k == 0 {
            drawn
                .label("tip path")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
        }
        chart
            .draw_series(run.into_iter().map(|p| Circle::new(p, 2, PATH.filled())))
            .map_err(e)?;
    }
    Ok(())
}

/// A closed curve to draw: its points (mm), style and legend.
type Outline = (Vec<(f64, f64)>, ShapeStyle, String);

/// The runs of consecutive points for which `inside` holds.
fn runs_inside(pts: &[(f64, f64)], inside: impl Fn(&(f64, f64)) -> bool) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut open = false;
    for p in pts {
        let now = inside(p);
        match (now, open) {
            (true, true) => runs.last_mut().expect("a run is open").push(*p),
            (true, false) => runs.push(vec![*p]),
            (false, _) => {}
        }
        open = now;
    }
    runs
}

type Chart2d<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The first and last tip positions (where inside the axes): a hollow circle, and a filled
/// one in the outcome's colour.
fn end_markers<'a, 'b: 'a>(
    path: &Path,
    chart: &mut Chart2d<'a, 'b>,
    first: Option<(f64, f64)>,
    last: Option<(f64, f64)>,
    rows: &[TraceRow],
) -> Result<()> {
    let e = |x: DrawingAreaErrorKind<_>| plot_error(path, x);
    let (label, colour) = outcome_style(rows.last().and_then(|r| r.outcome));
    let first_style = BLACK.stroke_width(2);
    if let Some(first) = first {
        chart
            .draw_series(std::iter::once(Circle::new(first, 6, first_style)))
            .map_err(e)?
            .label("first step")
            .legend(move |(x, y)| Circle::new((x + 9, y), 5, first_style));
    }
    if let Some(last) = last {
        chart
            .draw_series(std::iter::once(Circle::new(last, 7, colour.filled())))
            .map_err(e)?
            .label(format!("last step: {label}"))
            .legend(move |(x, y)| Circle::new((x + 9, y), 5, colour.filled()));
    }
    Ok(())
}

/// A time panel: steps on x, `y` range; returns the chart for the caller's series.
fn time_chart<'a, 'b: 'a>(
    path: &Path,
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    caption: &str,
    steps: usize,
    y: std::ops::Range<f64>,
    y_desc: &str,
) -> Result<Chart2d<'a, 'b>> {
    let e = |x: DrawingAreaErrorKind<_>| plot_error(path, x);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..(steps as f64 + 1.0), y)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("learning step")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc(y_desc)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    Ok(chart)
}

/// A vertical line at the last step in the outcome's colour, then the legend.
fn finish_time_chart<'a, 'b: 'a>(
    path: &Path,
    chart: &mut Chart2d<'a, 'b>,
    rows: &[TraceRow],
) -> Result<()> {
    let e = |x: DrawingAreaErrorKind<_>| plot_error(path, x);
    let last = rows.last().map_or(0, |r| r.step) as f64;
    let (label, colour) = outcome_style(rows.last().and_then(|r| r.outcome));
    let (y0, y1) = (chart.y_range().start, chart.y_range().end);
    let style = colour.stroke_width(2);
    chart
        .draw_series(LineSeries::new([(last, y0), (last, y1)], style))
        .map_err(e)?
        .label(format!("{label} (step {last:.0})"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    Ok(())
}

/// Draw `(x, y)` points as a labelled line.
fn line<'a, 'b: 'a>(
    path: &Path,
    chart: &mut Chart2d<'a, 'b>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
    name: String,
) -> Result<()> {
    chart
        .draw_series(LineSeries::new(pts, style))
        .map_err(|x| plot_error(path, x))?
        .label(name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
    Ok(())
}

/// The tip's height over the top face (mm), with the face and the success depth.
fn height_panel(
    path: &Path,
    area: &DrawingArea<BitMapBackend, Shift>,
    rows: &[TraceRow],
    info: &TracePlotInfo,
) -> Result<()> {
    let z: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.step as f64, r.tip.z * 1e3))
        .collect();
    let depth = info.success_depth * 1e3;
    let hi = z.iter().map(|p| p.1).fold(5.0, f64::max) + 3.0;
    let lo = z.iter().map(|p| p.1).fold(-depth, f64::min) - 3.0;
    let n = rows.len();
    let mut chart = time_chart(path, area, "tip height over the top face", n, lo..hi, "mm")?;
    let steps = [(0.0, 0.0), (n as f64 + 1.0, 0.0)];
    line(
        path,
        &mut chart,
        steps.to_vec(),
        HOLE.stroke_width(1),
        "top face".into(),
    )?;
    let inserted = [(0.0, -depth), (n as f64 + 1.0, -depth)];
    let name = format!("inserted ({depth:.0} mm down)");
    line(
        path,
        &mut chart,
        inserted.to_vec(),
        GOAL.stroke_width(1),
        name,
    )?;
    line(path, &mut chart, z, PATH.stroke_width(2), "tip z".into())?;
    finish_time_chart(path, &mut chart, rows)
}

/// The contact force (N): the filtered force the policy sees (norm and z part), and the
/// largest unfiltered tick force of each step, which the force limit is checked on.
fn force_panel(
    path: &Path,
    area: &DrawingArea<BitMapBackend, Shift>,
    rows: &[TraceRow],
    info: &TracePlotInfo,
) -> Result<()> {
    let norm: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.step as f64, r.force.norm()))
        .collect();
    let fz: Vec<(f64, f64)> = rows.iter().map(|r| (r.step as f64, r.force.z)).collect();
    let peak: Vec<(f64, f64)> = rows.iter().map(|r| (r.step as f64, r.peak_force)).collect();
    let hi = peak.iter().map(|p| p.1).fold(info.force_limit, f64::max) * 1.1;
    let lo = fz.iter().map(|p| p.1).fold(0.0, f64::min) * 1.1 - 2.0;
    let n = rows.len();
    let mut chart = time_chart(path, area, "contact force", n, lo..hi, "N")?;
    let limit = [(0.0, info.force_limit), (n as f64 + 1.0, info.force_limit)];
    let name = format!("limit {:.0} N", info.force_limit);
    line(
        path,
        &mut chart,
        limit.to_vec(),
        LIMIT.stroke_width(1),
        name,
    )?;
    line(
        path,
        &mut chart,
        fz,
        SECOND.stroke_width(2),
        "F_z (pressing: < 0)".into(),
    )?;
    let name = "peak |F| of a tick (the limit's test)".to_string();
    line(path, &mut chart, peak, THIRD.stroke_width(1), name)?;
    line(
        path,
        &mut chart,
        norm,
        PATH.stroke_width(2),
        "|F| (filtered)".into(),
    )?;
    finish_time_chart(path, &mut chart, rows)
}

/// The gains the action set: Kp_x on x and y (`force` false) or Kp_f on z (`force` true),
/// over their whole ranges.
fn gain_panel(
    path: &Path,
    area: &DrawingArea<BitMapBackend, Shift>,
    rows: &[TraceRow],
    info: &TracePlotInfo,
    force: bool,
) -> Result<()> {
    let n = rows.len();
    let at = |f: &dyn Fn(&TraceRow) -> f64| -> Vec<(f64, f64)> {
        rows.iter().map(|r| (r.step as f64, f(r))).collect()
    };
    if force {
        // In 1e-5 m/N, so the axis labels stay short.
        let top = info.kp_f_max * 1e5 * 1.08;
        let caption = "force gain Kp_f (z: force-controlled)";
        let mut chart = time_chart(path, area, caption, n, 0.0..top, "1e-5 m/N")?;
        let kp = at(&|r| r.kp_f.z * 1e5);
        line(path, &mut chart, kp, THIRD.stroke_width(2), "Kp_f,z".into())?;
        finish_time_chart(path, &mut chart, rows)
    } else {
        let top = info.kp_x_max * 1.08;
        let caption = "motion gain Kp_x (x, y: motion-controlled)";
        let mut chart = time_chart(path, area, caption, n, 0.0..top, "m/m")?;
        line(
            path,
            &mut chart,
            at(&|r| r.kp_x.x),
            PATH.stroke_width(2),
            "Kp_x,x".into(),
        )?;
        line(
            path,
            &mut chart,
            at(&|r| r.kp_x.y),
            SECOND.stroke_width(2),
            "Kp_x,y".into(),
        )?;
        finish_time_chart(path, &mut chart, rows)
    }
}
