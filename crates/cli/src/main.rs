//! The `graspgraph` command line.
//!
//! One subcommand group per concern, each in its own module `src/<group>.rs` with an `Args`
//! struct (clap derive) and `pub fn run(args) -> anyhow::Result<ExitCode>`. To add a group:
//! write the module, add `mod <group>;`, one variant to [`Command`] and one arm to `main`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

// All printing goes through these macros: the standard `print!` family panics when the reader
// went away (`graspgraph scenario list | head -1`).

/// `println!` that hands back the write error instead of panicking: output piped into a reader
/// that stops early (`| head`) ends the command quietly (see `main`). The line passes the
/// secrets scrubber.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let line = format!($($arg)*);
        writeln!(std::io::stdout().lock(), "{}", graspgraph_providers::scrub_secrets(&line))
    }};
}

/// [`out!`] for text that ends with its own newline (or none: a prompt), flushed.
macro_rules! out_text {
    ($text:expr) => {{
        use std::io::Write as _;
        let text = $text;
        let text = graspgraph_providers::scrub_secrets(AsRef::<str>::as_ref(&text));
        let mut stdout = std::io::stdout().lock();
        stdout
            .write_all(text.as_bytes())
            .and_then(|()| stdout.flush())
    }};
}

/// `eprintln!` that never panics (a status line whose reader went away is simply not shown);
/// the line passes the secrets scrubber.
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let line = format!($($arg)*);
        let _ = writeln!(
            std::io::stderr().lock(),
            "{}",
            graspgraph_providers::scrub_secrets(&line)
        );
    }};
}

mod bench;
mod graph;
mod interrupt;
mod kill;
mod models;
mod progress;
mod robot;
mod route;
mod run;
mod scenario;
mod sim;

/// graspgraph: language-to-action robotic manipulation through scene graphs.
#[derive(Debug, Parser)]
#[command(
    name = "graspgraph",
    version,
    about,
    long_about = None,
    after_help = "Example:\n  graspgraph run \"Organize the table\" --scenario exp3a --yes --out out/run"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommand groups.
#[derive(Debug, Subcommand)]
enum Command {
    #[command(
        after_help = "Example:\n  graspgraph graph show crates/scene_graph/tests/fixtures/exp_3a_initial.json"
    )]
    /// Scene-graph files: validate, show, diff, export.
    Graph(graph::GraphArgs),
    #[command(after_help = "Example:\n  graspgraph bench motion --json")]
    /// Benchmarks: motion planning, rendering, perception, the paper's Table I.
    Bench(bench::BenchArgs),
    #[command(after_help = "Example:\n  graspgraph scenario list")]
    /// Scenarios (the paper's ten experiments): list, show, validate.
    Scenario(scenario::ScenarioArgs),
    #[command(after_help = "Example:\n  graspgraph sim render --scenario exp3a --out out/render")]
    /// The simulator: render a scenario's scene.
    Sim(sim::SimArgs),
    #[command(
        after_help = "Example:\n  graspgraph run \"Move the orange between the apple and yarn\" --scenario exp1a --yes --out out/run\n  graspgraph run --resume out/run --yes\n\nExit status: 0 the goal holds at the end, 1 it does not, 2 an error (bad flags, a folder --resume cannot continue), 130 interrupted by Ctrl-C, 143 interrupted by SIGTERM (report.json then says \"ending\": \"interrupted\"; continue with --resume DIR)."
    )]
    /// Execute a request on the simulator: plan, confirm, act, report.
    Run(run::RunArgs),
    #[command(after_help = "Example:\n  graspgraph chat --scenario exp3a --out out/chat")]
    /// A dialogue with the robot on stdin/stdout.
    Chat(run::ChatArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Graph(args) => graph::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Scenario(args) => scenario::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Run(args) => run::run(args),
        Command::Chat(args) => run::chat(args),
    };
    result.unwrap_or_else(|error| {
        // The reader of our output went away: nothing is wrong with the command.
        let broken_pipe = error
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe);
        if broken_pipe {
            return ExitCode::SUCCESS;
        }
        note!("error: {error:#}");
        ExitCode::from(2)
    })
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::{CommandFactory, Parser};

    /// The words of an example line's first command (up to a pipe, redirection, `&` or `;`),
    /// double quotes grouping words.
    fn words(line: &str) -> Vec<String> {
        let mut words = Vec::new();
        let mut word = String::new();
        let mut quoted = false;
        for c in line.chars() {
            match c {
                '"' => quoted = !quoted,
                '|' | '>' | '&' | ';' if !quoted => break,
                c if c.is_whitespace() && !quoted => {
                    if !word.is_empty() {
                        words.push(std::mem::take(&mut word));
                    }
                }
                c => word.push(c),
            }
        }
        if !word.is_empty() {
            words.push(word);
        }
        words
    }

    /// Every command, with the words that reach it (`["graspgraph", "graph", "show"]`).
    fn commands(
        command: &clap::Command,
        path: Vec<String>,
        all: &mut Vec<(Vec<String>, clap::Command)>,
    ) {
        for sub in command.get_subcommands() {
            let mut sub_path = path.clone();
            sub_path.push(sub.get_name().to_string());
            commands(sub, sub_path, all);
        }
        all.push((path, command.clone()));
    }

    #[test]
    fn every_command_has_an_example_that_parses() {
        let mut all = Vec::new();
        commands(&Cli::command(), vec!["graspgraph".to_string()], &mut all);
        assert!(all.len() > 20, "{} commands", all.len());
        for (path, command) in all {
            let help = command
                .get_after_help()
                .map(ToString::to_string)
                .unwrap_or_default();
            let examples: Vec<&str> = help
                .lines()
                .map(str::trim)
                .filter(|l| l.starts_with("graspgraph "))
                .collect();
            assert!(!examples.is_empty(), "{path:?} has no example in its help");
            let mut shown = false;
            for example in examples {
                let words = words(example);
                if let Err(e) = Cli::try_parse_from(&words) {
                    panic!("the example of {path:?} does not parse: {example}\n{e}");
                }
                shown |= words.starts_with(&path);
            }
            // An example of a group shows one of its commands; a command's shows itself (beside
            // the commands it works with).
            assert!(shown, "{path:?}: no example shows it\n{help}");
        }
    }
}
