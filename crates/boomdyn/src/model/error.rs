//! Errors found while validating an arm or a scenario.

/// A parameter that cannot describe a physical arm. Field names are those of the scenario file;
/// indices in them are 1-based (`booms[2].length` is the second boom).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A number outside its allowed range.
    #[error("{field} = {value}: expected {expected}")]
    OutOfRange {
        /// Field path, e.g. `booms[1].length`.
        field: String,
        /// The offending value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// A cylinder end on a boom at an abscissa beyond the boom.
    #[error(
        "{field} = {abscissa} m lies outside boom {boom} (expected 0 <= abscissa <= {length} m)"
    )]
    AttachmentOutsideBoom {
        /// Field path, e.g. `cylinders[1].rod.at`.
        field: String,
        /// Boom number, 1-based.
        boom: usize,
        /// The abscissa given (m).
        abscissa: f64,
        /// The boom length (m).
        length: f64,
    },
    /// A reference to a boom that does not exist.
    #[error("{field} = {boom}: expected a boom number from 1 to {count}")]
    NoSuchBoom {
        /// Field path.
        field: String,
        /// The number given (1-based).
        boom: usize,
        /// How many booms there are.
        count: usize,
    },
    /// A vector whose length does not match the arm.
    #[error("{field} has {found} entries: expected {expected} ({why})")]
    WrongLength {
        /// Field path.
        field: String,
        /// Entries given.
        found: usize,
        /// Entries needed.
        expected: usize,
        /// What determines the expected count.
        why: &'static str,
    },
    /// A cylinder whose two ends coincide, so its axis and Jacobian are undefined.
    #[error("cylinders[{cylinder}]: length is {length} m at the initial state: expected a cylinder of nonzero length")]
    ZeroLengthCylinder {
        /// Cylinder number, 1-based.
        cylinder: usize,
        /// Its length (m).
        length: f64,
    },
    /// The hold forces cannot be computed for this arm.
    #[error("cannot compute hold preloads: {reason}")]
    HoldUnsolvable {
        /// Why.
        reason: String,
    },
    /// Anything else that is not allowed.
    #[error("{field}: {message}")]
    Invalid {
        /// Field path.
        field: String,
        /// What is wrong and what is expected.
        message: String,
    },
}

/// Check that `value` is finite and > 0.
pub(crate) fn positive(field: impl Into<String>, value: f64) -> Result<(), ModelError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ModelError::OutOfRange {
            field: field.into(),
            value,
            expected: "a finite number > 0",
        })
    }
}

/// Check that `value` is finite and >= 0.
pub(crate) fn non_negative(field: impl Into<String>, value: f64) -> Result<(), ModelError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ModelError::OutOfRange {
            field: field.into(),
            value,
            expected: "a finite number >= 0",
        })
    }
}

/// Check that `value` is finite.
pub(crate) fn finite(field: impl Into<String>, value: f64) -> Result<(), ModelError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ModelError::OutOfRange {
            field: field.into(),
            value,
            expected: "a finite number",
        })
    }
}
