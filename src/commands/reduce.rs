//! `difluxd reduce`: one set file in, one result document out.

use crate::output::outln;
use anyhow::{Context, Result};
use diflux_model::{Method, reduce};
use std::io::Read;
use std::path::Path;

/// Reduction method on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MethodArg {
    /// Nonlinear least squares over the full forward model.
    Exact,
    /// The seed paper's first-order compensation.
    FirstOrder,
}

/// Reads the set (a path or `-`), reduces it and prints the result JSON.
pub fn run(file: &Path, method: Option<MethodArg>) -> Result<()> {
    let (text, name) = if file == Path::new("-") {
        let mut text = String::new();
        std::io::stdin()
            .read_to_string(&mut text)
            .context("cannot read the set from standard input")?;
        (text, "<stdin>".to_string())
    } else {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read set file {}", file.display()))?;
        (text, file.display().to_string())
    };
    let set = diflux_formats::setfile::parse(&text).with_context(|| name.clone())?;
    let method = match (method, set.method) {
        (Some(MethodArg::Exact), _) => Method::Exact,
        (Some(MethodArg::FirstOrder), _) => Method::FirstOrder,
        (None, Some(m)) => m.into(),
        (None, None) => Method::Exact,
    };
    let readings = set.to_reading_set().with_context(|| name.clone())?;
    let offset = set.circle_offset().with_context(|| name.clone())?;
    let result = reduce(&readings, method)
        .map_err(diflux_formats::setfile::SetFileError::from)
        .with_context(|| format!("{name}: the set cannot be reduced"))?;
    outln!(
        "{}",
        diflux_formats::setfile::render_result(&result, offset)
    );
    Ok(())
}
