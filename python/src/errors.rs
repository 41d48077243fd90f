//! Rust errors as Python exceptions: a file that is not there (a model the search path does not
//! find, a scenario file) is `FileNotFoundError`, any other bad argument `ValueError`, a failure
//! while running `RuntimeError`; the message is the whole chain of causes, so it names the file,
//! field or value.

use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};

use inference::ckm::CkmError;
use inference::model_file::ModelFileError;
use inference::policy::PolicyError;

/// `e` and its sources, joined by ": ", and whether one of them is a missing file.
fn chain(e: &(dyn std::error::Error + 'static)) -> (String, bool) {
    let mut msg = e.to_string();
    let mut missing = false;
    let mut cur: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(s) = cur {
        missing |= is_missing(s);
        let text = s.to_string();
        if !msg.contains(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
        cur = s.source();
    }
    (msg, missing)
}

/// Whether `e` is a file that is not there: a model the search path did not find (wrapped
/// transparently by the CKM and policy errors, so seen through them), or a file not found.
fn is_missing(e: &(dyn std::error::Error + 'static)) -> bool {
    let not_found = |f: &ModelFileError| matches!(f, ModelFileError::NotFound { .. });
    e.downcast_ref::<ModelFileError>().is_some_and(not_found)
        || matches!(e.downcast_ref::<CkmError>(), Some(CkmError::File(f)) if not_found(f))
        || matches!(e.downcast_ref::<PolicyError>(), Some(PolicyError::File(f)) if not_found(f))
        || matches!(e.downcast_ref::<Box<PolicyError>>().map(|b| &**b), Some(PolicyError::File(f)) if not_found(f))
        || e.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::NotFound)
}

/// A bad argument (`FileNotFoundError` if it names a file that is not there).
pub fn value(e: impl std::error::Error + 'static) -> PyErr {
    match chain(&e) {
        (msg, true) => PyFileNotFoundError::new_err(msg),
        (msg, false) => PyValueError::new_err(msg),
    }
}

/// A failure while running.
pub fn runtime(e: impl std::error::Error + 'static) -> PyErr {
    PyRuntimeError::new_err(chain(&e).0)
}
