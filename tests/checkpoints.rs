//! Checkpoints survive what happens to files: a failing trial keeps every finished
//! one, a truncated, corrupted or other-format checkpoint is a typed error that
//! touches nothing, the trial before the last is kept, and a writer killed at any
//! moment leaves a checkpoint that loads.

use propel::Error;
use propel::learning::{
    Algorithm, CHECKPOINT, CHECKPOINT_FORMAT, Episode, Observer, PREVIOUS_CHECKPOINT, Runner,
    Silent, Trial,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("propel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A stand-in algorithm: its state is `width` copies of the last finished trial's
/// number, so a checkpoint mixing two writes shows; it fails at trial `fail_at`.
struct Counter {
    width: usize,
    fail_at: Option<usize>,
    last: usize,
}

impl Counter {
    fn new(width: usize, fail_at: Option<usize>) -> Self {
        Counter {
            width,
            fail_at,
            last: 0,
        }
    }
}

impl Algorithm for Counter {
    type State = Vec<f64>;
    fn trial(
        &mut self,
        trial: usize,
        rng: &mut StdRng,
        _: &mut dyn Observer,
    ) -> propel::Result<Trial> {
        if Some(trial) == self.fail_at {
            return Err(Error::Optimisation {
                reason: "a failing trial".into(),
            });
        }
        self.last = trial;
        let episode = Episode {
            states: Vec::new(),
            actions: Vec::new(),
            costs: vec![rng.random_range(0.0..1.0)],
        };
        Ok(Trial::exploration(trial, episode, false))
    }
    fn state(&self) -> Vec<f64> {
        vec![self.last as f64; self.width]
    }
    fn restore(&mut self, state: Vec<f64>) -> propel::Result<()> {
        self.last = state.first().map_or(0, |&k| k as usize);
        Ok(())
    }
}

/// The checkpoint in `dir` is whole: its state is the last trial's, all of it.
fn assert_whole(dir: &Path, width: usize) -> usize {
    let checkpoint = Runner::load::<Vec<f64>>(dir).expect("a checkpoint that loads");
    let trials = checkpoint.report.trials.len();
    assert!(trials >= 1);
    assert_eq!(checkpoint.format, CHECKPOINT_FORMAT);
    assert_eq!(checkpoint.state, vec![(trials - 1) as f64; width]);
    trials
}

#[test]
fn a_failing_trial_keeps_every_finished_one_in_the_checkpoint() {
    let dir = temp_dir("flaky");
    let mut runner = Runner::new(1, 5);
    runner.checkpoint_dir = Some(dir.clone());
    assert!(
        runner
            .run(&mut Counter::new(3, Some(2)), &mut Silent)
            .is_err()
    );
    assert_eq!(assert_whole(&dir, 3), 2);
    // A missing checkpoint is a typed error.
    assert!(matches!(
        Runner::load::<Vec<f64>>(&dir.join("nowhere")),
        Err(Error::Load { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn damaged_checkpoints_are_typed_errors_that_touch_nothing() {
    let dir = temp_dir("damaged");
    let mut runner = Runner::new(1, 3);
    runner.checkpoint_dir = Some(dir.clone());
    runner.settings = serde_json::json!({ "kept": true });
    runner
        .run(&mut Counter::new(4, None), &mut Silent)
        .expect("run");
    let path = dir.join(CHECKPOINT);
    let good = std::fs::read(&path).expect("checkpoint");
    // The trial before the last is kept beside it, and the settings in both.
    let previous = std::fs::read(dir.join(PREVIOUS_CHECKPOINT)).expect("previous");
    let loaded = Runner::load::<Vec<f64>>(&dir).expect("load");
    assert_eq!(loaded.runner.settings, runner.settings);
    assert_eq!(loaded.report.trials.len(), 4);

    let text = String::from_utf8(good.clone()).expect("utf-8");
    let other_format = text.replacen(
        &format!("\"format\":{CHECKPOINT_FORMAT}"),
        "\"format\":99",
        1,
    );
    assert_ne!(other_format, text);
    let no_format = text.replacen(&format!("\"format\":{CHECKPOINT_FORMAT},"), "", 1);
    let mut flipped = good.clone();
    flipped[good.len() / 2] = 0xFF;
    let wrong_state = text.replacen("\"state\":[3.0", "\"state\":[\"three\"", 1);
    assert_ne!(wrong_state, text);
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("truncated", good[..good.len() / 3].to_vec()),
        ("empty", Vec::new()),
        ("a flipped byte", flipped),
        ("not a checkpoint", b"{\"format\":1,\"seed\":3}".to_vec()),
        ("a mistyped state", wrong_state.into_bytes()),
        ("another format", other_format.into_bytes()),
        ("no format", no_format.into_bytes()),
    ];
    for (what, bytes) in cases {
        std::fs::write(&path, &bytes).expect("write");
        let result = Runner::load::<Vec<f64>>(&dir);
        match (what, &result) {
            (
                "another format",
                Err(Error::CheckpointFormat {
                    found, expected, ..
                }),
            ) => {
                assert_eq!((*found, *expected), (99, CHECKPOINT_FORMAT));
            }
            ("no format", Err(Error::CheckpointFormat { found, .. })) => assert_eq!(*found, 0),
            (_, Err(Error::Load { path: p, reason })) => {
                assert_eq!(p, &path.display().to_string(), "{what}");
                assert!(reason.contains(PREVIOUS_CHECKPOINT), "{what}: {reason}");
            }
            _ => panic!("{what}: {result:?}"),
        }
        // Neither file was touched.
        assert_eq!(std::fs::read(&path).expect("read"), bytes, "{what}");
        assert_eq!(
            std::fs::read(dir.join(PREVIOUS_CHECKPOINT)).expect("read"),
            previous
        );
    }
    // The kept one resumes the run from the trial before.
    std::fs::copy(dir.join(PREVIOUS_CHECKPOINT), &path).expect("copy");
    let checkpoint = Runner::load::<Vec<f64>>(&dir).expect("previous loads");
    assert_eq!(checkpoint.report.trials.len(), 3);
    let resumed = runner
        .resume(&mut Counter::new(4, None), &mut Silent, checkpoint)
        .expect("resume");
    assert_eq!(resumed.trials.len(), 4);
    assert_eq!(resumed.trials, loaded.report.trials);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Set in the child process of the next test: the folder to write checkpoints to.
const CHILD_DIR: &str = "PROPEL_CHECKPOINT_WRITER_DIR";
/// Entries of the child's state: about 2 MB of JSON, so a write takes a while.
const WIDTH: usize = 100_000;

/// The child of the next test (a no-op in a normal test run): continues the run in
/// its folder, or starts one, writing checkpoints until it is killed.
#[test]
fn checkpoint_writer_child() {
    let Some(dir) = std::env::var_os(CHILD_DIR) else {
        return;
    };
    let dir = PathBuf::from(dir);
    let mut runner = Runner::new(1, usize::MAX - 1);
    runner.checkpoint_dir = Some(dir.clone());
    let mut counter = Counter::new(WIDTH, None);
    match Runner::load::<Vec<f64>>(&dir) {
        Ok(checkpoint) => runner.resume(&mut counter, &mut Silent, checkpoint),
        Err(_) => runner.run(&mut counter, &mut Silent),
    }
    .expect("run");
}

#[test]
fn a_writer_killed_at_any_moment_leaves_a_checkpoint_that_loads() {
    let dir = temp_dir("killed");
    let mut rng = StdRng::seed_from_u64(11);
    let mut last = 0;
    for kill in 0..30 {
        let mut child = std::process::Command::new(std::env::current_exe().expect("exe"))
            .args(["checkpoint_writer_child", "--exact", "--test-threads=1"])
            .env(CHILD_DIR, &dir)
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("child");
        // The first checkpoint of a fresh folder, then a random moment.
        while kill == 0 && !dir.join(CHECKPOINT).exists() {
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(rng.random_range(20..150)));
        child.kill().expect("kill");
        child.wait().expect("wait");
        // Killed mid-write or not, the checkpoint is one whole write, and the run
        // (each child resumes it) never loses a trial.
        let trials = assert_whole(&dir, WIDTH);
        assert!(trials >= last, "{trials} trials after {last}");
        last = trials;
    }
    let _ = std::fs::remove_dir_all(&dir);
}
