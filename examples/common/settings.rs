//! A resumed run finishes the run it continues: the options a run was started with
//! are kept in its checkpoint ([`Runner::settings`]), and `--resume DIR` takes
//! them from there; an option given again on the command line overrides the saved
//! one and says so.

use clap::{ArgMatches, CommandFactory, FromArgMatches, parser::ValueSource};
use propel::learning::Runner;
use serde::de::IgnoredAny;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::error::Error;
use std::path::PathBuf;

/// The options given on a command line: argument id → its values as typed.
type Given = BTreeMap<String, Vec<String>>;

/// The command-line options of example `example` (its file name), resolved against
/// the checkpoint under `--resume DIR`, and the settings to keep in the run's
/// checkpoints.
pub fn parse_args<P: CommandFactory + FromArgMatches>(
    example: &str,
) -> Result<(P, Value), Box<dyn Error>> {
    let command = P::command();
    let matches = command.clone().get_matches();
    let mut given = given(&command, &matches);
    let Some(dir) = matches.get_one::<PathBuf>("resume") else {
        return Ok((P::from_arg_matches(&matches)?, record(example, &given)));
    };
    let checkpoint = Runner::load::<IgnoredAny>(dir)?;
    let saved = &checkpoint.runner.settings;
    if saved.is_null() {
        println!(
            "{} keeps no settings (written by an earlier propel): the run goes on with this command line's",
            dir.display()
        );
        return Ok((P::from_arg_matches(&matches)?, record(example, &given)));
    }
    let (saved_example, mut options): (String, Given) = (
        serde_json::from_value(saved["example"].clone())?,
        serde_json::from_value(saved["options"].clone())?,
    );
    if saved_example != example {
        return Err(format!(
            "{} holds a run of the {saved_example} example; resume it with \
             `cargo run --release --example {saved_example} -- --resume {}`",
            dir.display(),
            dir.display()
        )
        .into());
    }
    given.remove("resume");
    for (id, values) in given {
        match options.get(&id) {
            Some(old) if *old == values => {}
            Some(old) => println!(
                "--{id} {} given again: overrides the checkpoint's {}",
                values.join(","),
                old.join(",")
            ),
            None => println!(
                "--{id} {} given: overrides the checkpoint's default",
                values.join(",")
            ),
        }
        options.insert(id, values);
    }
    let settings = record(example, &options);
    options.insert("resume".into(), vec![dir.display().to_string()]);
    let argv = command_line(&command, &options);
    let resolved = command.try_get_matches_from(argv)?;
    Ok((P::from_arg_matches(&resolved)?, settings))
}

/// What a run keeps in its checkpoints: the example and the options it was given.
fn record(example: &str, options: &Given) -> Value {
    json!({ "example": example, "options": options })
}

/// The options of `command` typed on the command line (not their defaults).
fn given(command: &clap::Command, matches: &ArgMatches) -> Given {
    command
        .get_arguments()
        .map(|arg| arg.get_id())
        .filter(|id| matches.value_source(id.as_str()) == Some(ValueSource::CommandLine))
        .filter_map(|id| {
            let values = matches.get_raw(id.as_str())?;
            let values = values.map(|v| v.to_string_lossy().into_owned()).collect();
            Some((id.to_string(), values))
        })
        .collect()
}

/// The command line that gives `options` again.
fn command_line(command: &clap::Command, options: &Given) -> Vec<String> {
    let mut argv = vec![command.get_name().to_string()];
    for arg in command.get_arguments() {
        let Some(values) = options.get(arg.get_id().as_str()) else {
            continue;
        };
        let long = arg.get_long().unwrap_or(arg.get_id().as_str());
        if arg.get_action().takes_values() {
            argv.extend(values.iter().map(|v| format!("--{long}={v}")));
        } else {
            argv.push(format!("--{long}"));
        }
    }
    argv
}
