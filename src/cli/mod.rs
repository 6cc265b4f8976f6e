//! The command line: clap structs, the one-shot commands, and the mapping of errors to exit
//! codes. The only module that prints.

mod batch;
mod oneshot;
mod report;

use clap::{Parser, Subcommand};

/// Exit codes (documented in the README).
pub mod exit {
    /// Success.
    pub const OK: i32 = 0;
    /// A failure while working (an I/O error, a numerical failure that ends a command).
    pub const FAILURE: i32 = 1;
    /// Bad usage or bad input: wrong flags, a file that is not a valid configuration or job, a
    /// store that is missing, not ours, or from a newer schema; nothing was changed.
    pub const USAGE: i32 = 2;
    /// Stopped by SIGINT or SIGTERM; everything committed is kept: `resume` carries on.
    pub const INTERRUPTED: i32 = 3;
    /// Another run holds the store's lease, or another connection SQLite's write lock.
    pub const BUSY: i32 = 4;
}

/// An error with the exit code it deserves.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error("{0}")]
    Usage(String),
    #[error("{0}")]
    Busy(String),
    #[error("interrupted")]
    Interrupted,
    #[error(transparent)]
    Failure(#[from] anyhow::Error),
}

impl CliError {
    pub fn code(&self) -> i32 {
        match self {
            CliError::Usage(_) => exit::USAGE,
            CliError::Busy(_) => exit::BUSY,
            CliError::Interrupted => exit::INTERRUPTED,
            CliError::Failure(_) => exit::FAILURE,
        }
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "hydra-batch",
    version,
    about = "Maps the energy landscape of jammed granular packings with the hydra string method"
)]
pub struct Cli {
    /// Log level (logs go to stderr).
    #[arg(long, global = true, value_enum, ignore_case = true, default_value_t = LogLevel::Warn)]
    pub log: LogLevel,
    #[command(subcommand)]
    pub command: Command,
}

/// The levels of `--log`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogLevel {
    Error,
    Warn,
    Info,
    Debug,
    Trace,
}

impl LogLevel {
    fn filter(self) -> tracing_subscriber::filter::LevelFilter {
        use tracing_subscriber::filter::LevelFilter;
        match self {
            LogLevel::Error => LevelFilter::ERROR,
            LogLevel::Warn => LevelFilter::WARN,
            LogLevel::Info => LevelFilter::INFO,
            LogLevel::Debug => LevelFilter::DEBUG,
            LogLevel::Trace => LevelFilter::TRACE,
        }
    }
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Minimise one configuration and classify the minimum; prints JSON.
    Minimize(oneshot::MinimizeArgs),
    /// Climb K strings from one minimum, verify and connect the saddles; prints JSON.
    Saddles(oneshot::SaddlesArgs),
    /// Create a store from a job file and find the starting minimum.
    Init(batch::InitArgs),
    /// Explore until the job's budget is reached or nothing is left.
    Run(batch::RunArgs),
    /// Carry on after any stop (Ctrl-C, SIGTERM, kill -9, a crash).
    Resume(batch::RunArgs),
    /// Progress of a store: explored, queued, found, outcomes, rate, time left.
    Status(batch::StatusArgs),
    /// Run a read-only SQL query on a store.
    Sql(batch::SqlArgs),
    /// Write the paper's figures, a summary and index.html for one or more stores.
    Report(report::ReportArgs),
    /// Export a store's network: graphml, gexf, pathsample or csv.
    Export(report::ExportArgs),
}

/// Parse, run, and return the exit code. Messages go to stderr, results to stdout.
pub fn main() -> i32 {
    ignore_file_size_signal();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { exit::USAGE } else { exit::OK };
        }
    };
    init_tracing(cli.log);
    let result = match cli.command {
        Command::Minimize(args) => oneshot::minimize(args),
        Command::Saddles(args) => oneshot::saddles(args),
        Command::Init(args) => batch::init(args),
        Command::Run(args) => batch::run(args, "run"),
        Command::Resume(args) => batch::run(args, "resume"),
        Command::Status(args) => batch::status(args),
        Command::Sql(args) => batch::sql(args),
        Command::Report(args) => report::report(args),
        Command::Export(args) => report::export(args),
    };
    match result {
        Ok(()) => exit::OK,
        Err(e) => {
            match &e {
                CliError::Usage(m) | CliError::Busy(m) => eprintln!("hydra-batch: error: {m}"),
                // Library errors carry their causes in their own message.
                CliError::Failure(err) => eprintln!("hydra-batch: error: {err}"),
                CliError::Interrupted => {}
            }
            e.code()
        }
    }
}

fn init_tracing(level: LogLevel) {
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_max_level(level.filter())
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}

/// A file size limit (`ulimit -f`) sends SIGXFSZ, whose default action kills the process without a
/// word. Ignored, the write fails with EFBIG instead, and the error reaches the user like a full
/// disk, with the store consistent.
fn ignore_file_size_signal() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to SIG_IGN at start-up, before any thread exists,
    // installs no handler code and is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}
