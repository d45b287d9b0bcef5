//! Min–max normalisation to [0.1, 0.9] (the eipl convention), per dimension.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of [`Bounds`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum NormalizeError {
    /// No data to take bounds from.
    #[error("cannot take bounds of an empty array")]
    Empty,
    /// Rows of different lengths.
    #[error("row {row} has {got} values, expected {expected}")]
    Ragged {
        /// The row index.
        row: usize,
        /// Its length.
        got: usize,
        /// The first row's length.
        expected: usize,
    },
    /// A value that is not finite.
    #[error("value at row {row}, dimension {dim} is not finite ({value})")]
    NotFinite {
        /// The row.
        row: usize,
        /// The dimension.
        dim: usize,
        /// The value.
        value: f64,
    },
    /// A vector of the wrong length.
    #[error("expected {expected} values, got {got}")]
    Length {
        /// Dimensions of the bounds.
        expected: usize,
        /// Given.
        got: usize,
    },
}

/// Per-dimension bounds of a modality and the affine map of `[min, max]` onto
/// `[LOW, HIGH]`. A constant dimension maps to the middle of the range.
///
/// ```
/// use dpl_model::Bounds;
/// let b = Bounds::from_rows(&[vec![0.0, 5.0], vec![2.0, 5.0]]).unwrap();
/// assert_eq!(b.normalize(&[2.0, 5.0]).unwrap(), vec![0.9, 0.5]);
/// assert_eq!(b.denormalize(&[0.1, 0.5]).unwrap(), vec![0.0, 5.0]);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    /// Smallest value of each dimension.
    pub min: Vec<f64>,
    /// Largest value of each dimension.
    pub max: Vec<f64>,
}

impl Bounds {
    /// Lower end of the normalised range.
    pub const LOW: f64 = 0.1;
    /// Upper end of the normalised range.
    pub const HIGH: f64 = 0.9;

    /// Bounds over rows of equal length with finite values.
    pub fn from_rows(rows: &[Vec<f64>]) -> Result<Self, NormalizeError> {
        let first = rows.first().ok_or(NormalizeError::Empty)?;
        let n = first.len();
        let mut min = vec![f64::INFINITY; n];
        let mut max = vec![f64::NEG_INFINITY; n];
        for (row, r) in rows.iter().enumerate() {
            if r.len() != n {
                return Err(NormalizeError::Ragged {
                    row,
                    got: r.len(),
                    expected: n,
                });
            }
            for (dim, &value) in r.iter().enumerate() {
                if !value.is_finite() {
                    return Err(NormalizeError::NotFinite { row, dim, value });
                }
                min[dim] = min[dim].min(value);
                max[dim] = max[dim].max(value);
            }
        }
        Ok(Self { min, max })
    }

    /// Number of dimensions.
    pub fn len(&self) -> usize {
        self.min.len()
    }

    /// Whether there are no dimensions.
    pub fn is_empty(&self) -> bool {
        self.min.is_empty()
    }

    fn check(&self, x: &[f64]) -> Result<(), NormalizeError> {
        if x.len() == self.len() {
            Ok(())
        } else {
            Err(NormalizeError::Length {
                expected: self.len(),
                got: x.len(),
            })
        }
    }

    /// Maps raw values into [0.1, 0.9] (values outside the bounds map outside the range).
    pub fn normalize(&self, x: &[f64]) -> Result<Vec<f64>, NormalizeError> {
        self.check(x)?;
        Ok(x.iter()
            .zip(self.min.iter().zip(&self.max))
            .map(|(&v, (&lo, &hi))| {
                let span = hi - lo;
                if span > 0.0 {
                    Self::LOW + (v - lo) / span * (Self::HIGH - Self::LOW)
                } else {
                    (Self::LOW + Self::HIGH) / 2.0
                }
            })
            .collect())
    }

    /// The inverse of [`Self::normalize`].
    pub fn denormalize(&self, y: &[f64]) -> Result<Vec<f64>, NormalizeError> {
        self.check(y)?;
        Ok(y.iter()
            .zip(self.min.iter().zip(&self.max))
            .map(|(&v, (&lo, &hi))| {
                let span = hi - lo;
                if span > 0.0 {
                    lo + (v - Self::LOW) / (Self::HIGH - Self::LOW) * span
                } else {
                    lo
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let rows = vec![
            vec![-1.0, 10.0, 3.0],
            vec![1.0, 20.0, 3.0],
            vec![0.0, 15.0, 3.0],
        ];
        let b = Bounds::from_rows(&rows).unwrap();
        for r in &rows {
            let y = b.normalize(r).unwrap();
            assert!(y.iter().all(|v| (0.1 - 1e-12..=0.9 + 1e-12).contains(v)));
            let back = b.denormalize(&y).unwrap();
            for (a, c) in back.iter().zip(r) {
                assert!((a - c).abs() < 1e-12);
            }
        }
        assert_eq!(Bounds::from_rows(&[]), Err(NormalizeError::Empty));
        assert!(matches!(
            Bounds::from_rows(&[vec![1.0], vec![1.0, 2.0]]),
            Err(NormalizeError::Ragged { row: 1, .. })
        ));
        assert!(matches!(
            Bounds::from_rows(&[vec![f64::NAN]]),
            Err(NormalizeError::NotFinite { .. })
        ));
        assert!(b.normalize(&[1.0]).is_err());
    }
}
