//! PNG charts of the study (plotters, bitmap backend, embedded DejaVu Sans font): the
//! scenarios' bars (success and mean steps, ours beside the paper's) and the training curves
//! (episode return and evaluation success against environment steps) read back from the
//! training CSV logs.

use std::path::Path;
use std::sync::Once;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, register_font};

use crate::error::{Error, Result};
use crate::study::escape::Acting;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

pub(crate) fn fonts() {
    REGISTER.call_once(|| {
        // The embedded font parses: a failure here is a build defect, not user input.
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

pub(crate) fn plot_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Invalid(format!("cannot draw {}: {e}", path.display()))
}

/// One scenario's bar: our figures and the paper's (if it reports one).
#[derive(Debug, Clone)]
pub struct ScenarioBar {
    pub label: String,
    pub success_pct: f64,
    pub mean_steps: f64,
    pub paper_success_pct: Option<f64>,
    pub paper_mean_steps: Option<f64>,
    /// A scripted baseline (drawn in its own colour).
    pub scripted: bool,
}

const OURS: RGBColor = RGBColor(31, 119, 180);
const PAPER: RGBColor = RGBColor(200, 200, 200);
const SCRIPT: RGBColor = RGBColor(255, 127, 14);

/// Two panels side by side: success rate (%) and mean steps per episode.
pub fn scenario_bars(path: &Path, bars: &[ScenarioBar]) -> Result<()> {
    fonts();
    let root = BitMapBackend::new(path, (1400, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let panels = root.split_evenly((2, 1));
    let max_steps = bars
        .iter()
        .flat_map(|b| [Some(b.mean_steps), b.paper_mean_steps])
        .flatten()
        .fold(10.0f64, f64::max)
        * 1.15;
    let n = bars.len();
    for (k, panel) in panels.iter().enumerate() {
        let (title, top) = if k == 0 {
            ("success rate (%)", 110.0)
        } else {
            ("mean steps per episode", max_steps)
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 24))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..n as f64, 0.0..top)
            .map_err(|e| plot_error(path, e))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| plot_error(path, e))?;
        // Category labels under each group, placed in pixels (the axis would pick its own ticks).
        for (i, b) in bars.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(i as f64 + 0.5, 0.0));
            let style = TextStyle::from(("sans-serif", 13).into_font())
                .pos(Pos::new(HPos::Center, VPos::Top));
            root.draw(&Text::new(b.label.clone(), (px, py + 8), style))
                .map_err(|e| plot_error(path, e))?;
        }
        draw_bars(path, &mut chart, bars, k == 0, top)?;
        if k == 0 {
            draw_legend(path, &mut chart)?;
        }
    }
    root.present().map_err(|e| plot_error(path, e))?;
    Ok(())
}

/// A chart of f64 by f64 (the panels of [`scenario_bars`] and [`training_curves`]).
type Chart2d<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Each scenario's bar (ours or the script's), the paper's beside it, our figure on top;
/// `success`: the success panel, else the mean-steps one.
fn draw_bars<'a, 'b: 'a>(
    path: &Path,
    chart: &mut Chart2d<'a, 'b>,
    bars: &[ScenarioBar],
    success: bool,
    top: f64,
) -> Result<()> {
    for (i, b) in bars.iter().enumerate() {
        let x = i as f64;
        let (ours, paper) = if success {
            (b.success_pct, b.paper_success_pct)
        } else {
            (b.mean_steps, b.paper_mean_steps)
        };
        let colour = if b.scripted { SCRIPT } else { OURS };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x + 0.12, 0.0), (x + 0.5, ours)],
                colour.filled(),
            )))
            .map_err(|e| plot_error(path, e))?;
        if let Some(p) = paper {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x + 0.5, 0.0), (x + 0.88, p)],
                    PAPER.filled(),
                )))
                .map_err(|e| plot_error(path, e))?;
        }
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{ours:.0}"),
                (x + 0.16, ours + top * 0.01),
                ("sans-serif", 14),
            )))
            .map_err(|e| plot_error(path, e))?;
    }
    Ok(())
}

fn draw_legend<'a, 'b: 'a>(path: &Path, chart: &mut Chart2d<'a, 'b>) -> Result<()> {
    for (name, colour) in [
        ("pegrl", OURS),
        ("scripted search", SCRIPT),
        ("paper", PAPER),
    ] {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.0, 0.0), (0.0, 0.0)],
                colour.filled(),
            )))
            .map_err(|e| plot_error(path, e))?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], colour.filled()));
    }
    legend_lower_right(path, chart)
}

/// The series' legend in the lower right corner of a chart.
fn legend_lower_right<'a, 'b: 'a>(path: &Path, chart: &mut Chart2d<'a, 'b>) -> Result<()> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| plot_error(path, e))?;
    Ok(())
}

/// Points read from one training CSV log.
#[derive(Debug, Clone, Default)]
pub struct TrainingCurve {
    pub label: String,
    /// (env step, episode return) per finished episode.
    pub returns: Vec<(f64, f64)>,
    /// (env step, evaluation success %) per periodic evaluation in the training task's
    /// nominal cell ("eval" rows).
    pub eval_success: Vec<(f64, f64)>,
    /// (env step, success %) per periodic evaluation with the stall escape in the training
    /// task's nominal cell, for a run judged in another ("eval_escape" rows; those written
    /// before 2026-12-25 use the escape's earlier rule, and appear in logs of any run).
    pub escape_success: Vec<(f64, f64)>,
    /// (env step, success %) per periodic evaluation in the evaluation cell ("eval_cell" rows;
    /// empty for a run that trains in it, and in logs written before they were added).
    pub cell_success: Vec<(f64, f64)>,
    /// (env step, success %) per periodic evaluation with the stall escape in the judged cell
    /// ("eval_cell_escape" rows; empty in logs written before they were added).
    pub cell_escape_success: Vec<(f64, f64)>,
    /// How the agent is judged acting: the judged evaluations are that acting's where the log
    /// has them ([`TrainingCurve::judged_acting`]).
    pub acting: Acting,
    /// Training speed (env steps/s, averaged over the run segment) at the last evaluation.
    pub steps_per_s: Option<f64>,
}

/// Read a training log written by `study::train` (columns found by header name).
pub fn read_training_csv(path: &Path, label: &str) -> Result<TrainingCurve> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let bad = |m: &str| Error::Invalid(format!("{}: {m}", path.display()));
    let (kind, step) = (
        col("kind").ok_or_else(|| bad("no `kind` column"))?,
        col("step").ok_or_else(|| bad("no `step` column"))?,
    );
    let ret = col("episode_return").ok_or_else(|| bad("no `episode_return` column"))?;
    let eval = col("eval_success_pct").ok_or_else(|| bad("no `eval_success_pct` column"))?;
    let speed = col("steps_per_s");
    let mut curve = TrainingCurve {
        label: label.to_string(),
        ..Default::default()
    };
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
        match (f.get(kind).copied(), num(step)) {
            (Some("episode"), Some(s)) => {
                if let Some(r) = num(ret) {
                    curve.returns.push((s, r));
                }
            }
            (Some("eval"), Some(s)) => {
                if let Some(e) = num(eval) {
                    curve.eval_success.push((s, e));
                }
                if let Some(v) = speed.and_then(num) {
                    curve.steps_per_s = Some(v);
                }
            }
            (Some("eval_escape"), Some(s)) => {
                if let Some(e) = num(eval) {
                    curve.escape_success.push((s, e));
                }
            }
            (Some("eval_cell"), Some(s)) => {
                if let Some(e) = num(eval) {
                    curve.cell_success.push((s, e));
                }
            }
            (Some("eval_cell_escape"), Some(s)) => {
                if let Some(e) = num(eval) {
                    curve.cell_escape_success.push((s, e));
                }
            }
            _ => {}
        }
    }
    Ok(curve)
}

impl TrainingCurve {
    /// The periodic evaluations of an agent acting so in the cell it is judged in
    /// (`configs/task.toml`), if the log has them. Acting on `tanh(mean)`: the "eval_cell" rows
    /// where the log has them (a run that trains on another task), else the "eval" rows (a run
    /// that trains in it, or a log written before those rows were added). With the stall
    /// escape: the "eval_cell_escape" rows.
    pub fn in_judged_cell(&self, acting: Acting) -> Option<&[(f64, f64)]> {
        let rows = match acting {
            Acting::Mean if self.cell_success.is_empty() => &self.eval_success,
            Acting::Mean => &self.cell_success,
            Acting::StallEscape => &self.cell_escape_success,
        };
        (acting == Acting::Mean || !rows.is_empty()).then_some(rows.as_slice())
    }

    /// The same in the training task's nominal cell, when that is not the judged one (logs
    /// with "eval_cell" rows). The escape's "eval_escape" rows count only in a log that also
    /// has its "eval_cell_escape" rows: without those they were written with its earlier rule.
    pub fn in_training_cell_acting(&self, acting: Acting) -> Option<&[(f64, f64)]> {
        let rows = match acting {
            Acting::Mean => &self.eval_success,
            Acting::StallEscape if self.cell_escape_success.is_empty() => return None,
            Acting::StallEscape => &self.escape_success,
        };
        (!self.cell_success.is_empty() && !rows.is_empty()).then_some(rows.as_slice())
    }

    /// The acting the judged evaluations are of: `self.acting` if the log has its rows in the
    /// judged cell, else `tanh(mean)`.
    pub fn judged_acting(&self) -> Acting {
        match self.in_judged_cell(self.acting) {
            Some(_) => self.acting,
            None => Acting::Mean,
        }
    }

    /// The periodic evaluations the agent is judged by: in the judged cell, acting as
    /// [`TrainingCurve::judged_acting`].
    pub fn judged(&self) -> &[(f64, f64)] {
        self.in_judged_cell(self.judged_acting())
            .unwrap_or_default()
    }

    /// The periodic evaluations in the training task's nominal cell when that is not the
    /// judged one, acting as the judged ones.
    pub fn in_training_cell(&self) -> Option<&[(f64, f64)]> {
        self.in_training_cell_acting(self.judged_acting())
    }

    /// The first environment step at which the judged periodic evaluation reached `pct` %.
    pub fn first_reaching(&self, pct: f64) -> Option<f64> {
        self.first_reaching_after(pct, f64::NEG_INFINITY)
    }

    /// The step of the first judged evaluation after `step` with success ≥ `pct`.
    pub fn first_reaching_after(&self, pct: f64, step: f64) -> Option<f64> {
        Self::first_after(self.judged(), pct, step)
    }

    /// The step of the first evaluation of `points` after `step` with success ≥ `pct`.
    pub fn first_after(points: &[(f64, f64)], pct: f64, step: f64) -> Option<f64> {
        (points.iter())
            .find(|p| p.0 > step && p.1 >= pct)
            .map(|p| p.0)
    }

    /// The lowest evaluation of `points` after `step`.
    pub fn lowest_after(points: &[(f64, f64)], step: f64) -> Option<f64> {
        (points.iter())
            .filter(|p| p.0 > step)
            .map(|p| p.1)
            .reduce(f64::min)
    }

    /// The last logged environment step.
    pub fn last_step(&self) -> f64 {
        self.returns
            .iter()
            .chain(&self.eval_success)
            .chain(&self.cell_success)
            .chain(&self.cell_escape_success)
            .map(|p| p.0)
            .fold(0.0, f64::max)
    }
}

/// "35k", or "3.5k" on an axis that ends below 20k.
fn kilo_steps(x: f64, max_x: f64) -> String {
    if max_x < 20_000.0 {
        format!("{:.1}k", x / 1000.0)
    } else {
        format!("{:.0}k", x / 1000.0)
    }
}

/// Moving average over a window of `w` points.
fn smooth(points: &[(f64, f64)], w: usize) -> Vec<(f64, f64)> {
    let w = w.max(1);
    let mut out = Vec::with_capacity(points.len());
    let mut sum = 0.0;
    for (i, &(x, y)) in points.iter().enumerate() {
        sum += y;
        if i >= w {
            sum -= points[i - w].1;
        }
        out.push((x, sum / (i + 1).min(w) as f64));
    }
    out
}

const CURVE_COLOURS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// Two panels: smoothed episode return and evaluation success, against env steps.
pub fn training_curves(path: &Path, curves: &[TrainingCurve]) -> Result<()> {
    fonts();
    let root = BitMapBackend::new(path, (1400, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let panels = root.split_evenly((1, 2));
    let max_x = curves
        .iter()
        .flat_map(|c| c.returns.iter().chain(&c.eval_success).map(|p| p.0))
        .fold(1000.0f64, f64::max);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in curves {
        for &(_, r) in &smooth(&c.returns, 50) {
            lo = lo.min(r);
            hi = hi.max(r);
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (-10.0, 110.0);
    }
    let pad = 0.05 * (hi - lo).max(1.0);
    for (k, panel) in panels.iter().enumerate() {
        let (title, y_range) = if k == 0 {
            (
                "episode return (moving average of 50)",
                (lo - pad)..(hi + pad),
            )
        } else {
            ("evaluation success (%)", 0.0..105.0)
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 24))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..max_x, y_range)
            .map_err(|e| plot_error(path, e))?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .x_label_formatter(&|x| kilo_steps(*x, max_x))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| plot_error(path, e))?;
        for (i, c) in curves.iter().enumerate() {
            let colour = CURVE_COLOURS[i % CURVE_COLOURS.len()];
            let pts = if k == 0 {
                smooth(&c.returns, 50)
            } else {
                c.judged().to_vec()
            };
            if k == 1 {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                    .map_err(|e| plot_error(path, e))?;
            }
            chart
                .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
                .map_err(|e| plot_error(path, e))?
                .label(c.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
                });
        }
        legend_lower_right(path, &mut chart)?;
    }
    root.present().map_err(|e| plot_error(path, e))?;
    Ok(())
}

/// One recipe's periodic evaluations across seeds.
#[derive(Debug, Clone, Default)]
pub struct SeedBand {
    pub label: String,
    /// (env step, mean, min, max) of the success %.
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// Evaluation success over environment steps across seeds: per recipe the mean as a line and
/// the min–max band.
pub fn seed_bands(path: &Path, bands: &[SeedBand]) -> Result<()> {
    fonts();
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let max_x = bands
        .iter()
        .flat_map(|b| b.points.iter().map(|p| p.0))
        .fold(1000.0f64, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "evaluation success across seeds (mean, min–max band)",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..max_x, 0.0..105.0)
        .map_err(|e| plot_error(path, e))?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc("success (%)")
        .x_label_formatter(&|x| kilo_steps(*x, max_x))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| plot_error(path, e))?;
    for (i, SeedBand { label, points }) in bands.iter().enumerate() {
        let colour = CURVE_COLOURS[i % CURVE_COLOURS.len()];
        // Each line narrower than the ones under it, so recipes at the same success (say 100 %)
        // stay visible side by side.
        let width = u32::try_from(2 * (bands.len() - i)).unwrap_or(2);
        let outline: Vec<(f64, f64)> = points
            .iter()
            .map(|p| (p.0, p.3))
            .chain(points.iter().rev().map(|p| (p.0, p.2)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                outline,
                colour.mix(0.2).filled(),
            )))
            .map_err(|e| plot_error(path, e))?;
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|p| (p.0, p.1)),
                colour.stroke_width(width),
            ))
            .map_err(|e| plot_error(path, e))?
            .label(label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
            });
    }
    legend_lower_right(path, &mut chart)?;
    root.present().map_err(|e| plot_error(path, e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_smooths_and_keeps_length() {
        let pts: Vec<(f64, f64)> = (0..10)
            .map(|i| (i as f64, if i % 2 == 0 { 0.0 } else { 2.0 }))
            .collect();
        let s = smooth(&pts, 2);
        assert_eq!(s.len(), 10);
        assert!(s[5..].iter().all(|p| (p.1 - 1.0).abs() < 1e-12));
    }

    #[test]
    fn reads_episode_and_eval_rows_by_header() {
        let dir = std::env::temp_dir().join(format!("pegrl-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("log.csv");
        std::fs::write(
            &csv,
            "kind,step,episode,episode_return,eval_success_pct\nepisode,100,1,-3.5,\neval,200,,,40\neval_cell,200,,,70\neval_cell_escape,200,,,80\neval_escape,200,,,90\nepisode,300,2,97.0,\n",
        )
        .unwrap();
        let mut c = read_training_csv(&csv, "x").unwrap();
        assert_eq!(c.returns, vec![(100.0, -3.5), (300.0, 97.0)]);
        assert_eq!(c.eval_success, vec![(200.0, 40.0)]);
        assert_eq!(c.escape_success, vec![(200.0, 90.0)]);
        assert_eq!(c.cell_success, vec![(200.0, 70.0)]);
        assert_eq!(c.cell_escape_success, vec![(200.0, 80.0)]);
        // The judged evaluations are the evaluation cell's where the log has them, acting as
        // the curve is judged; the training cell's beside them act the same.
        c.acting = Acting::StallEscape;
        assert_eq!(c.judged(), [(200.0, 80.0)]);
        assert_eq!(c.in_training_cell(), Some([(200.0, 90.0)].as_slice()));
        c.acting = Acting::Mean;
        assert_eq!(c.judged(), [(200.0, 70.0)]);
        assert_eq!(c.in_training_cell(), Some([(200.0, 40.0)].as_slice()));
        assert_eq!(c.first_reaching(60.0), Some(200.0));
        assert_eq!(c.first_reaching(80.0), None);
        assert_eq!(c.last_step(), 300.0);
        // Logs from before the escape's judged rows: their "eval_escape" rows (the earlier
        // rule) are never read, the mean is judged.
        for (name, rows) in [
            ("old", "eval,200,,,40\neval_escape,200,,,90\n"),
            (
                "cell",
                "eval,200,,,10\neval_cell,200,,,40\neval_escape,200,,,90\n",
            ),
        ] {
            let old = dir.join(format!("{name}.csv"));
            let header = "kind,step,episode,episode_return,eval_success_pct\n";
            std::fs::write(&old, format!("{header}{rows}")).unwrap();
            let mut before = read_training_csv(&old, "old").unwrap();
            before.acting = Acting::StallEscape;
            assert_eq!(before.judged_acting(), Acting::Mean, "{name}");
            assert_eq!(before.judged(), [(200.0, 40.0)], "{name}");
            assert_eq!(
                before.in_training_cell_acting(Acting::StallEscape),
                None,
                "{name}"
            );
        }
        let png = dir.join("curves.png");
        training_curves(&png, &[c]).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    }
}

#[cfg(test)]
mod bar_tests {
    use super::*;

    #[test]
    fn scenario_bars_draw_a_png() {
        let dir = std::env::temp_dir().join(format!("pegrl-bars-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let png = dir.join("bars.png");
        let bars = vec![
            ScenarioBar {
                label: "1: UR5e→UR5e".into(),
                success_pct: 99.0,
                mean_steps: 80.0,
                paper_success_pct: Some(100.0),
                paper_mean_steps: Some(126.0),
                scripted: false,
            },
            ScenarioBar {
                label: "4: Panda→UR5e 0-shot".into(),
                success_pct: 10.0,
                mean_steps: 190.0,
                paper_success_pct: None,
                paper_mean_steps: None,
                scripted: false,
            },
            ScenarioBar {
                label: "spiral ur5e".into(),
                success_pct: 100.0,
                mean_steps: 103.0,
                paper_success_pct: None,
                paper_mean_steps: None,
                scripted: true,
            },
        ];
        scenario_bars(&png, &bars).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    }
}
