//! Rust errors as Python exceptions: bad arguments are `ValueError`, a missing file
//! `FileNotFoundError`, a failure while running `RuntimeError`; the message is the whole
//! chain of causes, so it names the file, field or value.

use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};

/// `e` and its sources, joined by ": ".
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut msg = e.to_string();
    let mut src = e.source();
    while let Some(s) = src {
        let text = s.to_string();
        if !msg.contains(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
        src = s.source();
    }
    msg
}

/// A bad argument.
pub fn value(e: impl std::error::Error + 'static) -> PyErr {
    PyValueError::new_err(chain(&e))
}

/// A failure while running.
pub fn runtime(e: impl std::error::Error + 'static) -> PyErr {
    PyRuntimeError::new_err(chain(&e))
}

/// A file that is not there.
pub fn not_found(what: &str, path: &std::path::Path) -> PyErr {
    PyFileNotFoundError::new_err(format!("{what} {} not found", path.display()))
}
