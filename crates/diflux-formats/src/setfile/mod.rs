//! The reading-set exchange format, version 1 (`docs/reduce-format.md`): a JSON document with
//! the readings of one DI set, as `difluxd reduce` reads it and other tools may write it.
//!
//! Parsing is strict (unknown fields are errors, so a misspelt optional field is never silently
//! ignored); every error names the field by its JSON path.

mod input;
mod output;

pub use input::{
    MarkFile, MarkReadingFile, MethodName, ReadingFile, SetFile, VarValues, VariometerFile,
    WriteOptions,
};
pub use output::{render_result, result_json};

/// Why a set file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SetFileError {
    /// Not JSON, or not the shape of a set file.
    #[error("line {line}, column {column}: {message}")]
    Syntax {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What serde_json reported.
        message: String,
    },
    /// A field with a value the format does not allow.
    #[error("{path}: {reason}")]
    Invalid {
        /// JSON path of the field, e.g. `readings[3].phi_deg`.
        path: String,
        /// Why.
        reason: String,
    },
    /// The set is well-formed but cannot be reduced.
    #[error(transparent)]
    Reduce(#[from] diflux_model::ReduceError),
}

/// Parses and checks a set file.
pub fn parse(text: &str) -> Result<SetFile, SetFileError> {
    let set: SetFile = serde_json::from_str(text).map_err(|e| SetFileError::Syntax {
        line: e.line(),
        column: e.column(),
        // serde quotes the offending value whole: a 10 MB string would bury the message.
        message: crate::echo::clipped(e.to_string().split(" at line ").next().unwrap_or_default()),
    })?;
    set.check()?;
    Ok(set)
}
