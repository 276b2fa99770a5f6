//! The comparison of methods over seeds from their JSON summaries: the table of the
//! seeds' figures (experience to solve, constraint violations per 100 trials) and a
//! plot of success and violations against the trial number.

use plotters::prelude::*;
use serde::Deserialize;
use std::error::Error;
use std::fmt;
use std::path::Path;

/// One run's summary, as `--report` writes it (the fields the table reads).
#[derive(Debug, Deserialize)]
struct Run {
    method: String,
    seed: u64,
    experience_seconds_to_solve: Option<f64>,
    trials: Vec<RunTrial>,
}

#[derive(Debug, Deserialize)]
struct RunTrial {
    trial: usize,
    solved: bool,
    constraint_violated: bool,
    replan_seconds_median: Option<f64>,
    replan_seconds_max: Option<f64>,
}

/// The runs of every method, in the order the methods first appear.
pub struct Table {
    methods: Vec<(String, Vec<Run>)>,
}

impl Table {
    /// Groups the summaries by method.
    pub fn new(summaries: &[serde_json::Value]) -> Result<Self, Box<dyn Error>> {
        let mut methods: Vec<(String, Vec<Run>)> = Vec::new();
        for s in summaries {
            let run: Run = serde_json::from_value(s.clone())?;
            match methods.iter_mut().find(|(m, _)| *m == run.method) {
                Some((_, runs)) => runs.push(run),
                None => methods.push((run.method.clone(), vec![run])),
            }
        }
        Ok(Table { methods })
    }

    /// Fraction of runs whose trial k was solved, and of those whose trial k left the
    /// constraint set, per trial k (over the runs that reached trial k).
    fn per_trial(runs: &[Run]) -> Vec<(usize, f64, f64)> {
        let last = runs.iter().map(|r| r.trials.len()).max().unwrap_or(0);
        (1..last)
            .filter_map(|k| {
                let at: Vec<&RunTrial> = runs.iter().filter_map(|r| r.trials.get(k)).collect();
                let n = at.len() as f64;
                let share =
                    |f: &dyn Fn(&RunTrial) -> bool| at.iter().filter(|t| f(t)).count() as f64 / n;
                (n > 0.0).then(|| (k, share(&|t| t.solved), share(&|t| t.constraint_violated)))
            })
            .collect()
    }

    /// Success and violations against the trial number, one line per method.
    pub fn plot(&self, path: &Path) -> Result<(), Box<dyn Error>> {
        let root = SVGBackend::new(path, (900, 700)).into_drawing_area();
        root.fill(&WHITE)?;
        let panels = root.split_evenly((2, 1));
        let last = self
            .methods
            .iter()
            .flat_map(|(_, runs)| runs.iter().map(|r| r.trials.len()))
            .max()
            .unwrap_or(2)
            .max(2);
        for (panel, (title, pick)) in panels.iter().zip([
            ("share of seeds whose trial solved the swing-up", 1),
            ("share of seeds whose trial left the track", 2),
        ]) {
            let mut chart = ChartBuilder::on(panel)
                .caption(title, ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(40)
                .build_cartesian_2d(1.0..(last - 1) as f64, 0.0..1.05)?;
            chart.configure_mesh().x_desc("trial").draw()?;
            for (i, (method, runs)) in self.methods.iter().enumerate() {
                let colour = Palette99::pick(i).to_rgba();
                let points = Table::per_trial(runs)
                    .into_iter()
                    .map(|(k, solved, violated)| {
                        (k as f64, if pick == 1 { solved } else { violated })
                    });
                chart
                    .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
                    .label(method.as_str())
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour));
            }
            chart.configure_series_labels().border_style(BLACK).draw()?;
        }
        root.present()?;
        Ok(())
    }
}

/// The median of `v` (sorted in place); None when empty.
fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => None,
        n if n % 2 == 1 => Some(v[n / 2]),
        n => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

impl fmt::Display for Table {
    /// Per method: seeds solved; the median experience to solve over all seeds (an
    /// unsolved seed counts as never solving, so the median is "—" when half or more
    /// did not solve) and its ratio to PILCO's; learning trials that left the
    /// constraint set per 100; trials solved after the first solve; the median and the
    /// largest re-plan time.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let experience = |runs: &[Run]| {
            let mut e: Vec<f64> = runs
                .iter()
                .map(|r| r.experience_seconds_to_solve.unwrap_or(f64::INFINITY))
                .collect();
            median(&mut e).filter(|m| m.is_finite())
        };
        let pilco = self
            .methods
            .iter()
            .find(|(m, _)| m == "pilco")
            .and_then(|(_, runs)| experience(runs));
        writeln!(
            f,
            "{:<12} {:>7} {:>12} {:>9} {:>14} {:>12} {:>16}",
            "method",
            "solved",
            "experience",
            "vs PILCO",
            "violations/100",
            "held after",
            "re-plan med/max"
        )?;
        for (method, runs) in &self.methods {
            let solved = runs
                .iter()
                .filter(|r| r.experience_seconds_to_solve.is_some())
                .count();
            let e = experience(runs);
            let learning: Vec<&RunTrial> =
                runs.iter().flat_map(|r| r.trials.iter().skip(1)).collect();
            let violations = 100.0
                * learning.iter().filter(|t| t.constraint_violated).count() as f64
                / learning.len().max(1) as f64;
            let (mut held, mut after) = (0, 0);
            for r in runs {
                if let Some(first) = r.trials.iter().find(|t| t.solved) {
                    let later = r.trials.iter().filter(|t| t.trial > first.trial);
                    for t in later {
                        after += 1;
                        held += usize::from(t.solved);
                    }
                }
            }
            let mut medians: Vec<f64> = learning
                .iter()
                .filter_map(|t| t.replan_seconds_median)
                .collect();
            let worst = learning
                .iter()
                .filter_map(|t| t.replan_seconds_max)
                .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))));
            let show = |x: Option<f64>, unit: &str| {
                x.map_or("—".to_string(), |x| format!("{x:.1}{unit}"))
            };
            writeln!(
                f,
                "{:<12} {:>7} {:>12} {:>9} {:>14.1} {:>12} {:>16}",
                method,
                format!("{solved}/{}", runs.len()),
                show(e, " s"),
                match (e, pilco) {
                    (Some(e), Some(p)) => format!("{:.0} %", 100.0 * e / p),
                    _ => "—".into(),
                },
                violations,
                format!("{held}/{after}"),
                format!("{}/{}", show(median(&mut medians), " s"), show(worst, " s")),
            )?;
        }
        let seeds: Vec<String> = self
            .methods
            .first()
            .map(|(_, runs)| runs.iter().map(|r| r.seed.to_string()).collect())
            .unwrap_or_default();
        write!(f, "seeds {}", seeds.join(", "))
    }
}
