//! A setting that cannot be used, as the validators below the config report it: the key
//! (relative to the table it was read from) and what is wrong with its value. The config adds
//! the file and the key's full path (the gonio crate's `config::ConfigError`).

/// A setting that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct SettingError {
    /// The key, e.g. `timeout_secs` or `ti.speed`.
    pub key: String,
    /// What is wrong, with the value found.
    pub message: String,
}

impl SettingError {
    /// The setting `key` is wrong because of `message`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> SettingError {
        SettingError {
            key: key.into(),
            message: message.into(),
        }
    }
}
