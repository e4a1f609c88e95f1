//! Errors of the plant crate.

/// What can go wrong when a plant is built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// A parameter is outside its domain; names the field and the value.
    #[error("invalid plant parameter `{field}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's field name, as in [`crate::PlantParams`].
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, PlantError>;
