//! A seed sweep: runs a learning example over many seeds, each as its own process
//! with its own JSON report, and summarises them — solved share, median solving
//! trial, wall time, the trials that failed after solving, and failures by kind
//! (a non-zero exit, a panic, a missing report, NaN in a report).
//!
//! Run: `cargo build --release --examples && cargo run --release --example sweep --
//! --example pilco_pendulum --seeds 1-20 --jobs 1 --out sweep_out` (options after
//! `--` go to every run, e.g. `-- --trials 10`). A seed whose report exists is not
//! run again, so a sweep interrupted is continued by running it again.
//!
//! **On a cluster**, let its scheduler run the seeds: `--print-jobs` writes one
//! command line per seed, the same ones this program runs, for GNU parallel
//! (`... --print-jobs | parallel -j 32`) or a Slurm array (`sed -n
//! "${SLURM_ARRAY_TASK_ID}p" jobs.txt | bash`); then `--summarise` reads the
//! reports and prints the table.

use clap::Parser;
use rayon::prelude::*;
use serde_json::Value;
use std::error::Error;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

#[derive(Parser, Debug)]
#[command(about = "Run a learning example over many seeds and summarise the reports")]
struct Args {
    /// The example to run (built beside this one in target/release/examples).
    #[arg(long, default_value = "pilco_pendulum")]
    example: String,
    /// Seeds: a list and ranges, `1-20` or `1,4,7-9`.
    #[arg(long, default_value = "1-5")]
    seeds: String,
    /// Runs at once.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Folder for the runs' folders, reports, logs and the summary.
    #[arg(long, default_value = "sweep_out")]
    out: PathBuf,
    /// Print the runs' command lines (one per seed) instead of running them.
    #[arg(long)]
    print_jobs: bool,
    /// Only read the reports in `--out` and print the summary.
    #[arg(long)]
    summarise: bool,
    /// Options passed to every run.
    #[arg(last = true)]
    extra: Vec<String>,
}

/// `1,4,7-9` → [1, 4, 7, 8, 9].
fn parse_seeds(text: &str) -> Result<Vec<u64>, Box<dyn Error>> {
    let mut seeds = Vec::new();
    for part in text.split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u64, u64) = (a.trim().parse()?, b.trim().parse()?);
                if b < a {
                    return Err(format!("seed range {part} runs backwards").into());
                }
                seeds.extend(a..=b);
            }
            None => seeds.push(part.trim().parse()?),
        }
    }
    if seeds.is_empty() {
        return Err("no seeds".into());
    }
    Ok(seeds)
}

/// One seed's run: its command line and where its files go.
struct Job {
    seed: u64,
    report: PathBuf,
    log: PathBuf,
    command: Vec<String>,
}

impl Job {
    fn new(args: &Args, binary: &Path, seed: u64) -> Self {
        let name = format!("{}-seed{seed}", args.example);
        let report = args.out.join(format!("{name}.json"));
        let mut command = vec![
            binary.display().to_string(),
            "--seed".into(),
            seed.to_string(),
            "--out".into(),
            args.out.join(&name).display().to_string(),
            "--report".into(),
            report.display().to_string(),
        ];
        command.extend(args.extra.iter().cloned());
        Job {
            seed,
            log: args.out.join(format!("{name}.log")),
            report,
            command,
        }
    }

    /// The shell line a scheduler runs.
    fn shell_line(&self) -> String {
        let quoted: Vec<String> = self.command.iter().map(|a| shell_quote(a)).collect();
        format!(
            "{} > {} 2>&1",
            quoted.join(" "),
            shell_quote(&self.log.display().to_string())
        )
    }

    /// Runs it (unless its report exists); the failure, if it failed.
    fn run(&self) -> Result<Option<String>, Box<dyn Error>> {
        if self.report.exists() {
            return Ok(None);
        }
        let log = std::fs::File::create(&self.log)?;
        let start = Instant::now();
        let status = Command::new(&self.command[0])
            .args(&self.command[1..])
            .stdout(log.try_clone()?)
            .stderr(log)
            .status()?;
        println!(
            "seed {}: {} in {:.0} s",
            self.seed,
            status,
            start.elapsed().as_secs_f64()
        );
        Ok(failure_of(status, &std::fs::read_to_string(&self.log)?))
    }
}

fn shell_quote(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_./=,:".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The kind of failure of a finished process, from its status and log.
fn failure_of(status: std::process::ExitStatus, log: &str) -> Option<String> {
    if status.success() {
        return None;
    }
    if log.contains("panicked at") {
        return Some("panic".into());
    }
    Some(match status.code() {
        Some(code) => format!("exit {code}"),
        None => "killed by a signal".into(),
    })
}

/// What one seed's report says.
#[derive(Debug, Default)]
struct Outcome {
    solved_at: Option<u64>,
    wall_seconds: f64,
    /// Learning trials after the first solved one, and how many of them failed.
    after_solving: (usize, usize),
    failure: Option<String>,
}

fn read_report(path: &Path) -> Outcome {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(_) => {
            return Outcome {
                failure: Some("no report".into()),
                ..Outcome::default()
            };
        }
    };
    let report: Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => {
            return Outcome {
                failure: Some(format!("unreadable report ({e})")),
                ..Outcome::default()
            };
        }
    };
    let trials = report["trials"].as_array().cloned().unwrap_or_default();
    // NaN and ±∞ are written as null: a learning trial must have finite costs.
    let nan = trials.iter().skip(1).any(|t| {
        !t["predicted_cost"].as_f64().is_some_and(f64::is_finite)
            || !t["real_cost"].as_f64().is_some_and(f64::is_finite)
    });
    let solved_at = report["solved_at_trial"].as_u64();
    let after = trials
        .iter()
        .filter(|t| solved_at.is_some_and(|k| t["trial"].as_u64().is_some_and(|j| j > k)));
    let failed = after
        .clone()
        .filter(|t| t["solved"] != Value::Bool(true))
        .count();
    Outcome {
        solved_at,
        wall_seconds: report["wall_seconds"].as_f64().unwrap_or(f64::NAN),
        after_solving: (after.count(), failed),
        failure: nan.then(|| "NaN in the report".into()),
    }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// The summary table (Markdown), one line per seed and the totals.
fn summary(example: &str, outcomes: &[(u64, Outcome)]) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| seed | solved at trial | wall s | failed after solving | failure |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|");
    for (seed, o) in outcomes {
        let _ = writeln!(
            t,
            "| {seed} | {} | {:.0} | {} of {} | {} |",
            o.solved_at.map_or("—".into(), |k| k.to_string()),
            o.wall_seconds,
            o.after_solving.1,
            o.after_solving.0,
            o.failure.as_deref().unwrap_or("—"),
        );
    }
    let n = outcomes.len();
    let solved: Vec<f64> = outcomes
        .iter()
        .filter_map(|(_, o)| o.solved_at.map(|k| k as f64))
        .collect();
    let walls: Vec<f64> = outcomes
        .iter()
        .map(|(_, o)| o.wall_seconds)
        .filter(|w| w.is_finite())
        .collect();
    let (after, failed) = outcomes.iter().fold((0, 0), |(a, f), (_, o)| {
        (a + o.after_solving.0, f + o.after_solving.1)
    });
    let mut kinds = std::collections::BTreeMap::<&str, usize>::new();
    for (_, o) in outcomes {
        if let Some(f) = &o.failure {
            *kinds.entry(f.as_str()).or_default() += 1;
        }
    }
    let fmt = |m: Option<f64>, digits: usize| m.map_or("—".into(), |v| format!("{v:.digits$}"));
    let _ = writeln!(
        t,
        "\n{example}: {} of {n} seeds solved; median solving trial {}; median wall {} s; \
         {failed} of {after} trials after solving failed; failures: {}",
        solved.len(),
        fmt(median(solved), 1),
        fmt(median(walls), 0),
        if kinds.is_empty() {
            "none".into()
        } else {
            kinds
                .iter()
                .map(|(k, c)| format!("{c} × {k}"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    );
    t
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    let seeds = parse_seeds(&args.seeds)?;
    let binary = std::env::current_exe()?
        .parent()
        .ok_or("no folder for the examples")?
        .join(&args.example);
    let jobs: Vec<Job> = seeds.iter().map(|&s| Job::new(&args, &binary, s)).collect();
    if args.print_jobs {
        for job in &jobs {
            println!("{}", job.shell_line());
        }
        return Ok(());
    }
    std::fs::create_dir_all(&args.out)?;
    let mut failures = std::collections::BTreeMap::new();
    if !args.summarise {
        if !binary.exists() {
            return Err(format!(
                "{} is not built: run `cargo build --release --examples` first",
                binary.display()
            )
            .into());
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(args.jobs.max(1))
            .build()?;
        let ran: Vec<(u64, Option<String>)> = pool.install(|| {
            jobs.par_iter()
                .map(|job| {
                    (
                        job.seed,
                        job.run()
                            .unwrap_or_else(|e| Some(format!("not started ({e})"))),
                    )
                })
                .collect()
        });
        failures.extend(ran.into_iter().filter_map(|(s, f)| f.map(|f| (s, f))));
    }
    let outcomes: Vec<(u64, Outcome)> = jobs
        .iter()
        .map(|job| {
            let mut o = read_report(&job.report);
            if let Some(f) = failures.remove(&job.seed) {
                o.failure = Some(f);
            }
            (job.seed, o)
        })
        .collect();
    let table = summary(&args.example, &outcomes);
    println!("\n{table}");
    let path = args.out.join(format!("{}-summary.md", args.example));
    std::fs::write(&path, &table)?;
    println!("summary: {}", path.display());
    if outcomes.iter().any(|(_, o)| o.failure.is_some()) {
        return Err("some runs failed (see the table)".into());
    }
    Ok(())
}
