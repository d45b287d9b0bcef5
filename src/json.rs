//! Reading back the JSON reports the pipeline writes. serde_json writes a non-finite float
//! (a faulted trial's metrics, a statistic over no trials) as `null`; [`f64_or_nan`] reads
//! it back as NaN, so a report survives the round trip.

use serde::{Deserialize, Deserializer};

/// Deserializes a float that may have been written as `null` (NaN).
pub fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Deserializes a list of floats whose entries may have been written as `null` (NaN).
pub fn vec_f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?
        .into_iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect())
}
