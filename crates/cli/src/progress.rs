//! What a run is doing, on stderr while it happens: a spinner naming the model call or tool that
//! is running (with its elapsed time) on a terminal, and one line per finished model call, tool
//! call and re-plan, stamped with the seconds since the run began. Without a terminal (a pipe, a
//! log file, CI) the spinner becomes a line when each call starts.

use graspgraph_interaction::{Event, Progress};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

/// The status display of one command.
pub struct Status {
    started: Instant,
    terminal: bool,
    /// What is running, innermost last (a tool call can ask a model), and the spinner showing it.
    running: Mutex<Running>,
}

#[derive(Default)]
struct Running {
    activities: Vec<(String, Instant)>,
    spinner: Option<ProgressBar>,
}

impl Status {
    /// A status display on stderr: a spinner when stderr is a terminal, lines otherwise.
    pub fn new() -> Arc<Self> {
        Arc::new(Self {
            started: Instant::now(),
            terminal: std::io::stderr().is_terminal(),
            running: Mutex::new(Running::default()),
        })
    }

    /// Runs `f` (a question to the user) with the spinner hidden, so it does not draw over it.
    pub fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        let spinner = self.lock().spinner.clone();
        match spinner {
            Some(spinner) => spinner.suspend(f),
            None => f(),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Running> {
        self.running.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Prints `text` stamped with the run's time; its further lines indented under the first.
    fn line(&self, running: &Running, text: &str) {
        let stamp = format!("[{:6.1} s] ", self.started.elapsed().as_secs_f64());
        let indent = " ".repeat(stamp.len() + 2);
        let mut lines = text.trim_end().lines();
        let mut block = format!("{stamp}{}", lines.next().unwrap_or_default());
        for line in lines {
            block.push('\n');
            block.push_str(&indent);
            block.push_str(line);
        }
        let print = || note!("{block}");
        match &running.spinner {
            Some(spinner) => spinner.suspend(print),
            None => print(),
        }
    }

    fn start(&self, running: &mut Running, activity: String) {
        if !self.terminal {
            self.line(running, &activity);
        }
        running.activities.push((activity, Instant::now()));
        self.show_innermost(running);
    }

    fn finish(&self, running: &mut Running, line: &str) {
        running.activities.pop();
        self.show_innermost(running);
        self.line(running, line);
    }

    /// The spinner shows the innermost activity, timed from its own start.
    fn show_innermost(&self, running: &mut Running) {
        if let Some(old) = running.spinner.take() {
            old.finish_and_clear();
        }
        let Some((activity, since)) = running.activities.last() else {
            return;
        };
        if !self.terminal {
            return;
        }
        let spinner = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr())
            .with_elapsed(since.elapsed())
            .with_style(
                ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            )
            .with_message(activity.clone());
        spinner.enable_steady_tick(Duration::from_millis(120));
        running.spinner = Some(spinner);
    }
}

impl Progress for Status {
    fn report(&self, event: &Event<'_>) {
        let mut running = self.lock();
        match *event {
            Event::ModelStarted { role, model } => {
                self.start(&mut running, format!("{role} model ({model}) is working"));
            }
            Event::ModelFinished {
                role,
                elapsed_s,
                completion_tokens,
                error,
            } => {
                let line = match (error, completion_tokens) {
                    (Some(error), _) => {
                        format!("{role} model failed after {elapsed_s:.1} s: {error}")
                    }
                    (None, Some(tokens)) => {
                        format!("{role} model answered in {elapsed_s:.1} s ({tokens} tokens)")
                    }
                    (None, None) => format!("{role} model answered in {elapsed_s:.1} s"),
                };
                self.finish(&mut running, &line);
            }
            Event::Replanning => self.line(&running, "re-planning"),
            Event::ToolStarted { name, arguments } => {
                self.start(&mut running, format!("{name} {arguments}"));
            }
            Event::ToolFinished {
                name,
                ok,
                text,
                elapsed_s,
            } => {
                let verdict = if ok { "ok" } else { "FAILED" };
                self.finish(
                    &mut running,
                    &format!("{name}: {verdict} in {elapsed_s:.1} s\n{text}"),
                );
            }
        }
    }
}
