//! Minimal NPY (format 1.0) reading and writing for `u8` and little-endian `f32` arrays, as
//! numpy's `np.save` / `np.load` use them.

use std::io::{Read, Write};
use std::path::Path;
use thiserror::Error;

/// Element types the datasets use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// `|u1`
    U8,
    /// `<f4`
    F32,
}

impl Dtype {
    fn descr(self) -> &'static str {
        match self {
            Self::U8 => "|u1",
            Self::F32 => "<f4",
        }
    }

    fn size(self) -> usize {
        match self {
            Self::U8 => 1,
            Self::F32 => 4,
        }
    }
}

/// Errors reading or writing NPY files.
#[derive(Debug, Error)]
pub enum NpyError {
    /// I/O failure.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Not an NPY file or an unsupported variant.
    #[error("{path}: not a valid .npy file: {reason}")]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// An array read from an NPY file.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Element type.
    pub dtype: Dtype,
    /// Shape.
    pub shape: Vec<usize>,
    /// Raw little-endian bytes.
    pub data: Vec<u8>,
}

impl NpyArray {
    /// The elements as `f32` (for `F32` arrays).
    pub fn to_f32(&self) -> Vec<f32> {
        self.data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    }
}

fn header(dtype: Dtype, shape: &[usize]) -> Vec<u8> {
    let dims = match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut dict = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
        dtype.descr(),
        dims
    );
    // magic (6) + version (2) + length (2) + dict + '\n' must be a multiple of 64.
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut out = Vec::with_capacity(10 + dict.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// Writes `data` (raw little-endian elements) as an NPY file.
pub fn write(path: &Path, dtype: Dtype, shape: &[usize], data: &[u8]) -> Result<(), NpyError> {
    let io = |source| NpyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let expected: usize = shape.iter().product::<usize>() * dtype.size();
    if expected != data.len() {
        return Err(NpyError::Format {
            path: path.to_path_buf(),
            reason: format!("shape {shape:?} needs {expected} bytes, got {}", data.len()),
        });
    }
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    f.write_all(&header(dtype, shape)).map_err(io)?;
    f.write_all(data).map_err(io)?;
    f.flush().map_err(io)
}

/// Writes `f32` values.
pub fn write_f32(path: &Path, shape: &[usize], values: &[f32]) -> Result<(), NpyError> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    write(path, Dtype::F32, shape, &bytes)
}

/// Reads an NPY file (format 1.x or 2.x, C order, `|u1` or `<f4`).
pub fn read(path: &Path) -> Result<NpyArray, NpyError> {
    let bad = |reason: String| NpyError::Format {
        path: path.to_path_buf(),
        reason,
    };
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|source| NpyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("missing the \\x93NUMPY magic".into()));
    }
    let (len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(bad(format!("unsupported format version {v}"))),
    };
    let dict = bytes
        .get(start..start + len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| bad("truncated header".into()))?;
    let field = |key: &str| -> Option<&str> {
        let i = dict.find(&format!("'{key}'"))? + key.len() + 2;
        let rest = dict[i..].trim_start().strip_prefix(':')?.trim_start();
        Some(rest)
    };
    let descr = field("descr")
        .and_then(|r| r.strip_prefix('\'').and_then(|r| r.split('\'').next()))
        .ok_or_else(|| bad("no descr".into()))?;
    let dtype = match descr {
        "|u1" | "<u1" | "u1" => Dtype::U8,
        "<f4" => Dtype::F32,
        other => {
            return Err(bad(format!(
                "dtype {other} is not supported (expected |u1 or <f4)"
            )));
        }
    };
    if field("fortran_order").is_some_and(|r| r.starts_with("True")) {
        return Err(bad("Fortran-ordered arrays are not supported".into()));
    }
    let shape_text = field("shape")
        .and_then(|r| r.strip_prefix('(').and_then(|r| r.split(')').next()))
        .ok_or_else(|| bad("no shape".into()))?;
    let shape = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| bad(format!("bad shape entry `{s}`")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let data = bytes[start + len..].to_vec();
    let expected = shape.iter().product::<usize>() * dtype.size();
    if data.len() != expected {
        return Err(bad(format!(
            "truncated or oversized data: shape {shape:?} needs {expected} bytes, the file holds {}",
            data.len()
        )));
    }
    Ok(NpyArray { dtype, shape, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        write_f32(&p, &[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, -6.5]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        let a = read(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.to_f32()[5], -6.5);
        let p1 = dir.path().join("b.npy");
        write(&p1, Dtype::U8, &[4], &[1, 2, 3, 4]).unwrap();
        assert_eq!(read(&p1).unwrap().shape, vec![4]);
        std::fs::write(&p1, &bytes[..bytes.len() - 3]).unwrap();
        assert!(read(&p1).unwrap_err().to_string().contains("truncated"));
    }
}
