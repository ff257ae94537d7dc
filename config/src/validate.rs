//! Value validation shared by every section: a section reports the first
//! bad field by its key (relative to the section) and what is wrong; the
//! loader turns that into file:line:column using the key's span.

/// One invalid value: the key relative to its section (`lambda`,
/// `odometry.slip`, `sensor[3].aperture_deg`) and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    /// Dotted key relative to the section; the loader prefixes the section and finds its span.
    pub key: String,
    /// What is wrong, for a person.
    pub message: String,
}

impl FieldError {
    /// An error at `key` saying `message`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// `Err(FieldError)` unless `ok`.
pub fn ensure(ok: bool, key: &str, message: impl Into<String>) -> Result<(), FieldError> {
    if ok {
        Ok(())
    } else {
        Err(FieldError::new(key, message))
    }
}
