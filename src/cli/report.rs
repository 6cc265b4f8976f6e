//! `report` and `export`: read-only over stores (the work is in `crate::report`).

use super::CliError;
use crate::report::export::{self, Format};
use crate::report::{self, ReportError};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// A store to report on; repeat for several (figures that compare runs overlay them).
    #[arg(long = "db", value_name = "FILE", required = true)]
    pub db: Vec<PathBuf>,
    /// The report directory: created, empty, or a previous report (anything else is refused).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// The store to export (opened read-only).
    #[arg(long, value_name = "FILE")]
    pub db: PathBuf,
    /// graphml and gexf write one file; pathsample and csv a directory.
    #[arg(long, value_enum)]
    pub format: Format,
    /// The file (graphml, gexf) or directory (pathsample, csv) to write; only a previous export of
    /// the same format is overwritten.
    #[arg(long, value_name = "PATH")]
    pub out: PathBuf,
}

fn report_error(e: ReportError) -> CliError {
    if e.is_usage() {
        CliError::Usage(e.to_string())
    } else {
        CliError::Failure(e.into())
    }
}

pub fn report(args: ReportArgs) -> Result<(), CliError> {
    let summary = report::write_report(&args.db, &args.out).map_err(report_error)?;
    eprintln!(
        "wrote {} with {} figures ({} not drawn for lack of data, see the page); open {}",
        args.out.display(),
        summary.figures.len(),
        summary.missing.len(),
        args.out.join("index.html").display()
    );
    Ok(())
}

pub fn export(args: ExportArgs) -> Result<(), CliError> {
    let files = export::export(&args.db, args.format, &args.out).map_err(report_error)?;
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    eprintln!("wrote {}", names.join(", "));
    Ok(())
}
