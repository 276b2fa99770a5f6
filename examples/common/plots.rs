//! The figures of a run: per trial the predicted state (mean ± 2σ) against the real
//! trajectory with the target and any state bound, and the expected cost per step
//! against the real one with the solved threshold; the learning curve, predicted
//! against real J per trial, and the cost over each trial's last second against the
//! threshold that decides whether it is solved.

use plotters::prelude::*;
use propel::costs::TrigSaturatingCost;
use propel::learning::{RunReport, Scenario, Trial};
use std::error::Error;
use std::path::Path;

/// What the figures draw beside the trajectories.
#[derive(Debug, Clone)]
pub struct Plots {
    /// One label per state variable.
    pub labels: Vec<&'static str>,
    /// Seconds per control step.
    pub dt: f64,
    /// The target state x\*.
    pub target: Vec<f64>,
    /// A trial is solved when the real cost stays below this …
    pub solved_below: f64,
    /// … over its last this many steps.
    pub solved_steps: usize,
    /// A state bound |x\[i\]| ≤ b as (i, b), dashed on state i's panel.
    pub bound: Option<(usize, f64)>,
}

impl Plots {
    /// The figures of `scenario`, with the state bound `bound` drawn.
    pub fn of<D>(scenario: &Scenario<D, TrigSaturatingCost>, bound: Option<(usize, f64)>) -> Self {
        Plots {
            labels: super::state_labels(&scenario.name),
            dt: scenario.system.dt,
            target: scenario.cost.target().iter().copied().collect(),
            solved_below: scenario.solved_below,
            solved_steps: scenario.solved_steps,
            bound,
        }
    }

    /// `trial_NN.svg` in `out`: one panel per state variable and one for the cost.
    pub fn trial(&self, trial: &Trial, out: &Path) -> Result<(), Box<dyn Error>> {
        std::fs::create_dir_all(out)?;
        let path = out.join(format!("trial_{:02}.svg", trial.summary.trial));
        let root = SVGBackend::new(&path, (1000, 800)).into_drawing_area();
        root.fill(&WHITE)?;
        let d = self.labels.len();
        let panels = root.split_evenly(((d + 1).div_ceil(2), 2));
        let seconds = |t: usize| t as f64 * self.dt;
        for (k, panel) in panels.iter().enumerate().take(d) {
            let real: Vec<(f64, f64)> = trial
                .states
                .iter()
                .enumerate()
                .map(|(t, x)| (seconds(t), x[k]))
                .collect();
            let band: Vec<(f64, f64, f64)> = trial
                .predicted
                .iter()
                .enumerate()
                .map(|(t, b)| {
                    (
                        seconds(t),
                        b.mean()[k],
                        2.0 * b.cov()[(k, k)].max(0.0).sqrt(),
                    )
                })
                .collect();
            let mut lines = Vec::new();
            if let Some(&x) = self.target.get(k) {
                lines.push(("target", x, GREEN.stroke_width(2)));
            }
            if let Some((_, b)) = self.bound.filter(|&(i, _)| i == k) {
                lines.push(("bound", b, BLACK.stroke_width(1)));
                lines.push(("", -b, BLACK.stroke_width(1)));
            }
            let end = seconds(trial.states.len().max(2) - 1);
            let mut chart = panel_plot(
                panel,
                (self.labels[k], "time (s)"),
                &real,
                &band,
                &lines,
                end,
            )?;
            legend(&mut chart)?;
        }
        if let Some(panel) = panels.get(d) {
            let real: Vec<(f64, f64)> = trial
                .costs
                .iter()
                .enumerate()
                .map(|(t, &c)| (seconds(t + 1), c))
                .collect();
            let band: Vec<(f64, f64, f64)> = trial
                .predicted_costs
                .iter()
                .enumerate()
                .map(|(t, &(m, v))| (seconds(t + 1), m, 2.0 * v.max(0.0).sqrt()))
                .collect();
            let lines = [("solved below", self.solved_below, GREEN.stroke_width(2))];
            let end = seconds(trial.costs.len().max(1));
            let mut chart = panel_plot(
                panel,
                ("cost per step", "time (s)"),
                &real,
                &band,
                &lines,
                end,
            )?;
            legend(&mut chart)?;
        }
        root.present()?;
        Ok(())
    }

    /// `learning_curve.svg`: J per trial, predicted and real, solved trials marked;
    /// and the largest real cost over each trial's last second against the threshold.
    pub fn learning_curve(&self, report: &RunReport, path: &Path) -> Result<(), Box<dyn Error>> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let root = SVGBackend::new(path, (800, 700)).into_drawing_area();
        root.fill(&WHITE)?;
        let (top, bottom) = root.split_vertically(420);
        let trial = |t: &Trial| t.summary.trial as f64;
        let real: Vec<(f64, f64)> = report
            .trials
            .iter()
            .map(|t| (trial(t), t.summary.real_cost))
            .collect();
        let band: Vec<(f64, f64, f64)> = report
            .trials
            .iter()
            .filter_map(|t| {
                let s = &t.summary;
                Some((trial(t), s.predicted_cost?, 2.0 * s.predicted_cost_std?))
            })
            .collect();
        let last = (report.trials.len().max(2) - 1) as f64;
        let mut chart = panel_plot(&top, ("J per trial", "trial"), &real, &band, &[], last)?;
        let solved = report.trials.iter().filter(|t| t.summary.solved);
        chart
            .draw_series(
                solved.map(|t| Circle::new((trial(t), t.summary.real_cost), 5, GREEN.filled())),
            )?
            .label("solved")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, GREEN.filled()));
        legend(&mut chart)?;
        let tail: Vec<(f64, f64)> = report
            .trials
            .iter()
            .map(|t| {
                let from = t.costs.len().saturating_sub(self.solved_steps);
                (
                    trial(t),
                    t.costs[from..].iter().copied().fold(0.0, f64::max),
                )
            })
            .collect();
        let lines = [("solved below", self.solved_below, GREEN.stroke_width(2))];
        let caption = ("largest real cost over each trial's last second", "trial");
        let mut chart = panel_plot(&bottom, caption, &tail, &[], &lines, last)?;
        legend(&mut chart)?;
        root.present()?;
        Ok(())
    }
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// One panel: the real values (red), the prediction's mean ± 2σ (blue, with `band`
/// as (x, mean, 2σ)) and horizontal lines (label, y, style; dashed), labelled for
/// the legend ([`legend`] draws it once every series is in).
fn panel_plot<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    (caption, x_desc): (&str, &str),
    real: &[(f64, f64)],
    band: &[(f64, f64, f64)],
    lines: &[(&'static str, f64, ShapeStyle)],
    x_end: f64,
) -> Result<Chart<'a, 'b>, Box<dyn Error>> {
    let ys = real
        .iter()
        .map(|p| p.1)
        .chain(band.iter().flat_map(|b| [b.1 - b.2, b.1 + b.2]))
        .chain(lines.iter().map(|l| l.1))
        .filter(|y| y.is_finite());
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    });
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 1.0) };
    let pad = 0.05 * (hi - lo).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..x_end.max(1e-9), (lo - pad)..(hi + pad))?;
    chart.configure_mesh().x_desc(x_desc).draw()?;
    for &(label, y, style) in lines {
        let series =
            chart.draw_series(DashedLineSeries::new([(0.0, y), (x_end, y)], 6, 4, style))?;
        if !label.is_empty() {
            series
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    if !band.is_empty() {
        let mut area: Vec<(f64, f64)> = band.iter().map(|b| (b.0, b.1 + b.2)).collect();
        area.extend(band.iter().rev().map(|b| (b.0, b.1 - b.2)));
        chart
            .draw_series(std::iter::once(Polygon::new(area, BLUE.mix(0.2))))?
            .label("predicted ± 2σ")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], BLUE.mix(0.2).filled()));
        chart
            .draw_series(LineSeries::new(band.iter().map(|b| (b.0, b.1)), &BLUE))?
            .label("predicted mean")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    }
    chart
        .draw_series(LineSeries::new(real.iter().copied(), &RED))?
        .label("real")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    Ok(chart)
}

/// The legend of every labelled series, top right.
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Result<(), Box<dyn Error>> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()?;
    Ok(())
}
