//! Parquet tables through arrow: the column types a LeRobot dataset uses (scalars,
//! fixed-size lists, lists of strings, the image struct) written from plain vectors and read
//! back into them, every mismatch an error naming the file and the column.

use super::LeRobotError;
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int64Type};
use arrow_array::{
    Array, ArrayRef, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Float64Array,
    Int64Array, ListArray, RecordBatch, StringArray, StructArray, UInt64Array,
};
use arrow_buffer::OffsetBuffer;
use arrow_schema::{DataType, Field, Fields, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A column to write: its name and values.
pub(super) type Column = (String, ArrayRef);

/// A `float32` scalar column.
pub(super) fn f32s(name: &str, v: Vec<f32>) -> Column {
    (name.into(), Arc::new(Float32Array::from(v)))
}

/// An `int64` scalar column.
pub(super) fn i64s(name: &str, v: Vec<i64>) -> Column {
    (name.into(), Arc::new(Int64Array::from(v)))
}

/// A `uint64` scalar column.
pub(super) fn u64s(name: &str, v: Vec<u64>) -> Column {
    (name.into(), Arc::new(UInt64Array::from(v)))
}

/// A `bool` column.
pub(super) fn bools(name: &str, v: Vec<bool>) -> Column {
    (name.into(), Arc::new(BooleanArray::from(v)))
}

/// A `string` column.
pub(super) fn strings(name: &str, v: Vec<String>) -> Column {
    (name.into(), Arc::new(StringArray::from(v)))
}

fn fixed_list(name: &str, width: usize, values: ArrayRef) -> Column {
    let item = Arc::new(Field::new_list_field(values.data_type().clone(), true));
    let array = FixedSizeListArray::new(item, width as i32, values, None);
    (name.into(), Arc::new(array))
}

/// A fixed-size list of `width` `float32` per row (a LeRobot feature of shape `[width]`).
pub(super) fn f32_lists(name: &str, width: usize, v: Vec<f32>) -> Column {
    fixed_list(name, width, Arc::new(Float32Array::from(v)))
}

/// A fixed-size list of `width` `float64` per row.
pub(super) fn f64_lists(name: &str, width: usize, v: Vec<f64>) -> Column {
    fixed_list(name, width, Arc::new(Float64Array::from(v)))
}

/// A fixed-size list of `width` `int64` per row.
pub(super) fn i64_lists(name: &str, width: usize, v: Vec<i64>) -> Column {
    fixed_list(name, width, Arc::new(Int64Array::from(v)))
}

/// A list of strings per row.
pub(super) fn string_lists(name: &str, v: &[Vec<String>]) -> Column {
    let values = StringArray::from(v.iter().flatten().cloned().collect::<Vec<_>>());
    let item = Arc::new(Field::new_list_field(DataType::Utf8, true));
    let offsets = OffsetBuffer::from_lengths(v.iter().map(Vec::len));
    let array = ListArray::new(item, offsets, Arc::new(values), None);
    (name.into(), Arc::new(array))
}

/// Hugging Face's image struct `{bytes: binary, path: string}`, the bytes PNG files and the
/// paths null.
pub(super) fn images(name: &str, png: &[Vec<u8>]) -> Column {
    let bytes = BinaryArray::from_iter_values(png.iter());
    let paths = StringArray::new_null(png.len());
    let fields = Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ]);
    let array = StructArray::new(fields, vec![Arc::new(bytes), Arc::new(paths)], None);
    (name.into(), Arc::new(array))
}

/// The values of a `string` or `large_string` array (`None`: another type); nulls read as
/// empty strings.
fn text(a: &dyn Array) -> Option<Vec<String>> {
    let owned = |v: Option<&str>| v.unwrap_or_default().to_string();
    a.as_string_opt::<i32>()
        .map(|s| s.iter().map(owned).collect())
        .or_else(|| {
            a.as_string_opt::<i64>()
                .map(|s| s.iter().map(owned).collect())
        })
}

/// Writes `columns` as one parquet file at `path` with `metadata` (`pandas`, `huggingface`)
/// both in the arrow schema (where pyarrow looks, its `ARROW:schema` entry) and as the
/// file's key-value metadata (where other parquet readers look).
pub(super) fn write(
    path: &Path,
    columns: Vec<Column>,
    metadata: Vec<(&str, String)>,
) -> Result<(), LeRobotError> {
    let parquet = |source| LeRobotError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let fields: Vec<Field> = columns
        .iter()
        .map(|(n, a)| Field::new(n, a.data_type().clone(), true))
        .collect();
    let schema_metadata: std::collections::HashMap<String, String> = metadata
        .iter()
        .map(|(k, v)| ((*k).to_string(), v.clone()))
        .collect();
    let schema = Arc::new(Schema::new_with_metadata(fields, schema_metadata));
    let arrays = columns.into_iter().map(|(_, a)| a).collect();
    let batch =
        RecordBatch::try_new(schema.clone(), arrays).map_err(|e| LeRobotError::Invalid {
            path: path.to_path_buf(),
            problem: e.to_string(),
        })?;
    let kv = metadata
        .into_iter()
        .map(|(k, v)| KeyValue::new(k.to_string(), v))
        .collect();
    let props = WriterProperties::builder()
        .set_key_value_metadata(Some(kv))
        .build();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(super::io(dir))?;
    }
    let file = std::fs::File::create(path).map_err(super::io(path))?;
    let mut writer = ArrowWriter::try_new(file, schema, Some(props)).map_err(parquet)?;
    writer.write(&batch).map_err(parquet)?;
    writer.close().map_err(parquet)?;
    Ok(())
}

/// A parquet file read into memory.
#[derive(Debug)]
pub(super) struct Table {
    /// The file.
    pub path: PathBuf,
    /// Its rows, in batches.
    batches: Vec<RecordBatch>,
    /// The file's key-value metadata and its arrow schema's.
    pub metadata: Vec<(String, String)>,
}

impl Table {
    /// Reads the parquet file at `path`.
    pub fn read(path: &Path) -> Result<Self, LeRobotError> {
        let parquet = |source| LeRobotError::Parquet {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(super::io(path))?;
        let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(parquet)?;
        // The file's key-value metadata, then what only the arrow schema carries.
        let mut metadata: Vec<(String, String)> = builder
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .map(|kv| {
                kv.iter()
                    .map(|e| (e.key.clone(), e.value.clone().unwrap_or_default()))
                    .collect()
            })
            .unwrap_or_default();
        for (k, v) in builder.schema().metadata() {
            if !metadata.iter().any(|(key, _)| key == k) {
                metadata.push((k.clone(), v.clone()));
            }
        }
        let batches = builder
            .build()
            .map_err(parquet)?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| LeRobotError::Invalid {
                path: path.to_path_buf(),
                problem: e.to_string(),
            })?;
        Ok(Self {
            path: path.to_path_buf(),
            batches,
            metadata,
        })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.batches.iter().map(RecordBatch::num_rows).sum()
    }

    /// Whether the table has a column `name`.
    pub fn has(&self, name: &str) -> bool {
        self.batches
            .first()
            .is_some_and(|b| b.schema().index_of(name).is_ok())
    }

    /// The error of a column that is missing or of another type.
    pub fn invalid(&self, problem: String) -> LeRobotError {
        LeRobotError::Invalid {
            path: self.path.clone(),
            problem,
        }
    }

    /// The column `name` of every batch, each converted by `get` (`None`: wrong type).
    fn each<'a, T>(
        &'a self,
        name: &str,
        expected: &str,
        get: impl Fn(&'a ArrayRef) -> Option<T>,
    ) -> Result<Vec<T>, LeRobotError> {
        let mut out = Vec::with_capacity(self.batches.len());
        for b in &self.batches {
            let column = b
                .column_by_name(name)
                .ok_or_else(|| self.invalid(format!("column `{name}` is missing")))?;
            out.push(get(column).ok_or_else(|| {
                self.invalid(format!(
                    "column `{name}` is {}, expected {expected}",
                    column.data_type()
                ))
            })?);
        }
        Ok(out)
    }

    /// An `int64` column.
    pub fn i64s(&self, name: &str) -> Result<Vec<i64>, LeRobotError> {
        let parts = self.each(name, "int64", |c| c.as_primitive_opt::<Int64Type>())?;
        Ok(parts
            .iter()
            .flat_map(|a| a.values().iter().copied())
            .collect())
    }

    /// A `float32` column.
    pub fn f32s(&self, name: &str) -> Result<Vec<f32>, LeRobotError> {
        let parts = self.each(name, "float", |c| c.as_primitive_opt::<Float32Type>())?;
        Ok(parts
            .iter()
            .flat_map(|a| a.values().iter().copied())
            .collect())
    }

    /// A stream of `width` floats per row: a fixed-size list, or a `float32`/`float64`
    /// scalar column when `width` is 1.
    pub fn floats(&self, name: &str, width: usize) -> Result<Vec<f32>, LeRobotError> {
        let list = self
            .batches
            .first()
            .and_then(|b| b.column_by_name(name))
            .is_some_and(|c| matches!(c.data_type(), DataType::FixedSizeList(..)));
        if list || width != 1 {
            return self.f32_lists(name, width);
        }
        let parts = self.each(name, "float", |c| {
            let f32s = c
                .as_primitive_opt::<Float32Type>()
                .map(|a| a.values().to_vec());
            f32s.or_else(|| {
                let f64s = c.as_primitive_opt::<Float64Type>()?;
                Some(f64s.values().iter().map(|x| *x as f32).collect())
            })
        })?;
        Ok(parts.concat())
    }

    /// A `string` or `large_string` column.
    pub fn strings(&self, name: &str) -> Result<Vec<String>, LeRobotError> {
        let parts = self.each(name, "string", |c| text(c.as_ref()))?;
        Ok(parts.concat())
    }

    /// A column of lists of strings.
    pub fn string_lists(&self, name: &str) -> Result<Vec<Vec<String>>, LeRobotError> {
        let parts = self.each(name, "list<string>", |c| {
            let list = c.as_list_opt::<i32>()?;
            text(list.values().as_ref())?;
            Some(list)
        })?;
        let mut out = Vec::new();
        for list in parts {
            for row in list.iter() {
                out.push(row.and_then(|r| text(r.as_ref())).unwrap_or_default());
            }
        }
        Ok(out)
    }

    /// A fixed-size list column of `float32` or `float64` (as `f32`) of `width` per row.
    pub fn f32_lists(&self, name: &str, width: usize) -> Result<Vec<f32>, LeRobotError> {
        let expected = format!("fixed_size_list<float>[{width}]");
        let parts = self.each(name, &expected, |c| {
            let list = c.as_fixed_size_list_opt()?;
            (list.value_length() as usize == width && list.null_count() == 0).then_some(list)
        })?;
        let mut out = Vec::new();
        for list in parts {
            let values = list.values();
            let start = list.offset() * width;
            let end = start + list.len() * width;
            if let Some(v) = values.as_primitive_opt::<Float32Type>() {
                out.extend_from_slice(&v.values()[start..end]);
            } else if let Some(v) = values.as_primitive_opt::<Float64Type>() {
                out.extend(v.values()[start..end].iter().map(|x| *x as f32));
            } else {
                return Err(self.invalid(format!(
                    "column `{name}` holds {}, expected float",
                    values.data_type()
                )));
            }
        }
        Ok(out)
    }

    /// An image-struct column: each row's encoded bytes.
    pub fn image_bytes(&self, name: &str) -> Result<Vec<Vec<u8>>, LeRobotError> {
        let parts = self.each(name, "struct<bytes: binary, path: string>", |c| {
            let s = c.as_struct_opt()?;
            s.column_by_name("bytes")?.as_binary_opt::<i32>()?;
            Some(s)
        })?;
        let mut out = Vec::new();
        for s in parts {
            let bytes = s
                .column_by_name("bytes")
                .and_then(|b| b.as_binary_opt::<i32>());
            for (row, b) in bytes.into_iter().flat_map(|b| b.iter()).enumerate() {
                out.push(
                    b.ok_or_else(|| {
                        self.invalid(format!("column `{name}`: row {row} has no image bytes"))
                    })?
                    .to_vec(),
                );
            }
        }
        Ok(out)
    }

    /// The value of the file's key-value metadata `key`.
    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}
