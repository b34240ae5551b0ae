//! rodload command-line entry: parse → dispatch → report errors with a non-zero exit.

use std::process::ExitCode;

use clap::Parser;
use rodload::cli::{Cli, Command};
use rodload::commands;
use rodload::sweep::SweepOptions;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Simulate { scenario, out, seed, gravity, no_plot, engine, strict } => {
            commands::simulate::run(scenario, out, *seed, *gravity, !no_plot, *engine, *strict)
        }
        Command::PaperScenarios { out } => commands::paper_scenarios::run(out),
        Command::Sweep(args) => commands::sweep::spec(args).and_then(|spec| {
            let opts = SweepOptions { out: args.out.clone(), shard: args.shard, jobs: args.jobs, progress: true };
            commands::sweep::run(&spec, &opts, args.plot)
        }),
        Command::Merge { dirs, out } => rodload::sweep::merge(dirs, out).map(|(rows, missing, dup)| {
            eprintln!("merged {rows} rows into {}/rows.csv ({dup} duplicates dropped)", out.display());
            if missing > 0 {
                eprintln!("warning: {missing} work items of the grid have no row yet (a shard is unfinished)");
            }
        }),
        Command::Plot { csv, out } => commands::sweep::plot(csv, out.as_deref()),
        Command::Regress { baseline, current, tolerances } => {
            match rodload::regress::run(baseline, current, tolerances.as_deref()) {
                Ok((failure, text)) => {
                    print!("{text}");
                    if let Some(why) = failure {
                        eprintln!("error: {why}, against {} (see the table above)", baseline.display());
                        return ExitCode::FAILURE;
                    }
                    Ok(())
                }
                Err(e) => Err(e),
            }
        }
        Command::Run { paths, seeds, out, engine } => commands::run::run(paths, *seeds, out, *engine),
        Command::Render(args) => commands::render::run(args),
        Command::Track(args) => match commands::track::run(args) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::FAILURE,
            Err(e) => Err(e),
        },
        Command::Extract(args) => commands::extract::run(args),
        Command::Estimate(args) => match commands::photo::estimate(args) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::FAILURE,
            Err(e) => Err(e),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", clip_lines(&rodload::error::cli_message(&e), 2000));
            ExitCode::FAILURE
        }
    }
}

/// `text` with each line cut to `max` characters: a parse error quotes the offending line,
/// which may be megabytes long.
fn clip_lines(text: &str, max: usize) -> String {
    let clip = |line: &str| match line.char_indices().nth(max) {
        Some((at, _)) => format!("{}… ({} more bytes)", &line[..at], line.len() - at),
        None => line.to_string(),
    };
    text.lines().map(clip).collect::<Vec<_>>().join("\n")
}
