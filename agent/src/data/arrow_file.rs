//! One episode as an Arrow IPC file, in the columns of Minari's
//! `ArrowStorage`: every column has `N + 1` rows for an episode of `N`
//! steps; `observations` fills them, `actions`, `rewards`, `terminations`
//! and `truncations` are padded with one zero/false row at the end.

use std::fs;
use std::io::{Cursor, Write};
use std::path::Path;
use std::sync::Arc;

use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch,
};
use arrow_ipc::reader::FileReader;
use arrow_ipc::writer::FileWriter;
use arrow_schema::{ArrowError, DataType, Field, Schema};
use ibc_envs::{BoxSpace, Space};

use super::error::{DatasetError, io_error};
use super::{Actions, Episode};

/// The file name `pyarrow.dataset.write_dataset` gives the one file of a
/// partition (Minari's episode folder).
pub(crate) const EPISODE_FILE: &str = "part-0.arrow";

/// The magic bytes that open and close an Arrow IPC file.
const MAGIC: &[u8] = b"ARROW1";

const OBSERVATIONS: &str = "observations";
const ACTIONS: &str = "actions";
const REWARDS: &str = "rewards";
const TERMINATIONS: &str = "terminations";
const TRUNCATIONS: &str = "truncations";

/// `fixed_size_list<item: float>[width]`, as pyarrow builds it.
fn f32_list_type(width: usize) -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, true)), width as i32)
}

fn f32_list(values: Vec<f32>, width: usize) -> Result<ArrayRef, ArrowError> {
    let field = Arc::new(Field::new("item", DataType::Float32, true));
    let list = FixedSizeListArray::try_new(field, width as i32, Arc::new(Float32Array::from(values)), None)?;
    Ok(Arc::new(list))
}

/// The Arrow type of the `actions` column for an action space.
fn action_type(space: &Space) -> DataType {
    match space {
        Space::Discrete(_) => DataType::Int64,
        Space::Box(b) => f32_list_type(b.dim()),
    }
}

fn episode_batch(ep: &Episode, action_space: &Space) -> Result<RecordBatch, ArrowError> {
    let n = ep.len();
    let actions: ArrayRef = match ep.actions() {
        Actions::Discrete(a) => {
            let mut padded = a.clone();
            padded.push(0);
            Arc::new(Int64Array::from(padded))
        }
        Actions::Continuous { dim, values } => {
            let mut padded = values.clone();
            padded.resize((n + 1) * dim, 0.0);
            f32_list(padded, *dim)?
        }
    };
    let mut rewards = ep.rewards().to_vec();
    rewards.push(0.0);
    let flags = |v: &[bool]| -> ArrayRef {
        let mut padded = v.to_vec();
        padded.push(false);
        Arc::new(BooleanArray::from(padded))
    };
    let schema = Schema::new(vec![
        Field::new(OBSERVATIONS, f32_list_type(ep.obs_dim()), true),
        Field::new(ACTIONS, action_type(action_space), true),
        Field::new(REWARDS, DataType::Float64, true),
        Field::new(TERMINATIONS, DataType::Boolean, true),
        Field::new(TRUNCATIONS, DataType::Boolean, true),
    ]);
    RecordBatch::try_new(
        Arc::new(schema),
        vec![
            f32_list(ep.observations().to_vec(), ep.obs_dim())?,
            actions,
            Arc::new(Float64Array::from(rewards)),
            flags(ep.terminations()),
            flags(ep.truncations()),
        ],
    )
}

/// Writes `ep` as an Arrow IPC file with one record batch and syncs it.
pub(crate) fn write_episode_file(path: &Path, ep: &Episode, action_space: &Space) -> Result<(), DatasetError> {
    let arrow = |source| DatasetError::Arrow {
        path: path.to_path_buf(),
        source,
    };
    let batch = episode_batch(ep, action_space).map_err(arrow)?;
    let mut bytes = Vec::new();
    {
        let mut writer = FileWriter::try_new(&mut bytes, &batch.schema()).map_err(arrow)?;
        writer.write(&batch).map_err(arrow)?;
        writer.finish().map_err(arrow)?;
    }
    let mut file = fs::File::create(path).map_err(|e| io_error(path, e))?;
    file.write_all(&bytes).map_err(|e| io_error(path, e))?;
    file.sync_all().map_err(|e| io_error(path, e))
}

/// The columns of one episode, validated against the spaces.
pub(crate) struct EpisodeColumns {
    pub observations: Vec<f32>,
    pub actions: Actions,
    pub rewards: Vec<f64>,
    pub terminations: Vec<bool>,
    pub truncations: Vec<bool>,
}

/// Reads the one record batch of an Arrow IPC file.
fn read_batch(path: &Path) -> Result<RecordBatch, DatasetError> {
    let bytes = fs::read(path).map_err(|e| io_error(path, e))?;
    if bytes.len() < 2 * MAGIC.len() + 4 || !bytes.ends_with(MAGIC) {
        return Err(DatasetError::TruncatedArrowFile {
            path: path.to_path_buf(),
            len: bytes.len() as u64,
        });
    }
    let arrow = |source| DatasetError::Arrow {
        path: path.to_path_buf(),
        source,
    };
    let mut reader = FileReader::try_new(Cursor::new(bytes), None).map_err(arrow)?;
    let found = reader.num_batches();
    if found != 1 {
        return Err(DatasetError::RecordBatchCount {
            path: path.to_path_buf(),
            found,
        });
    }
    match reader.next() {
        Some(batch) => batch.map_err(arrow),
        None => Err(DatasetError::RecordBatchCount {
            path: path.to_path_buf(),
            found: 0,
        }),
    }
}

/// Column checks with the file and the expected row count at hand.
struct Columns<'a> {
    path: &'a Path,
    batch: &'a RecordBatch,
    rows: usize,
}

impl<'a> Columns<'a> {
    fn type_error(&self, column: &'static str, expected: &DataType, found: &DataType) -> DatasetError {
        DatasetError::ColumnType {
            path: self.path.to_path_buf(),
            column,
            expected: expected.to_string(),
            found: found.to_string(),
        }
    }

    /// The column, present, without nulls and with `rows` rows.
    fn get(&self, column: &'static str) -> Result<&'a ArrayRef, DatasetError> {
        let array = self
            .batch
            .column_by_name(column)
            .ok_or_else(|| DatasetError::MissingColumn {
                path: self.path.to_path_buf(),
                column,
            })?;
        if array.len() != self.rows {
            return Err(DatasetError::RowCount {
                path: self.path.to_path_buf(),
                column,
                expected: self.rows,
                found: array.len(),
            });
        }
        if array.null_count() > 0 {
            return Err(DatasetError::NullValues {
                path: self.path.to_path_buf(),
                column,
            });
        }
        Ok(array)
    }

    /// A `fixed_size_list<float>` column as row-major values and its width.
    fn f32_rows(&self, column: &'static str, width: usize) -> Result<(Vec<f32>, usize), DatasetError> {
        let array = self.get(column)?;
        let expected = f32_list_type(width);
        let list = array
            .as_any()
            .downcast_ref::<FixedSizeListArray>()
            .filter(|l| l.value_type() == DataType::Float32)
            .ok_or_else(|| self.type_error(column, &expected, array.data_type()))?;
        let found = list.value_length() as usize;
        let values = list
            .values()
            .as_any()
            .downcast_ref::<Float32Array>()
            .ok_or_else(|| self.type_error(column, &expected, array.data_type()))?;
        let (start, len) = (list.value_offset_at(0), list.len() * found);
        if values.len() < start + len {
            return Err(self.type_error(column, &expected, array.data_type()));
        }
        let used = values.slice(start, len);
        if used.null_count() > 0 {
            return Err(DatasetError::NullValues {
                path: self.path.to_path_buf(),
                column,
            });
        }
        Ok((used.values().to_vec(), found))
    }

    fn downcast<T: 'static>(&self, column: &'static str, expected: DataType) -> Result<&'a T, DatasetError> {
        let array = self.get(column)?;
        array
            .as_any()
            .downcast_ref::<T>()
            .ok_or_else(|| self.type_error(column, &expected, array.data_type()))
    }

    /// A boolean column without its padding row.
    fn flags(&self, column: &'static str) -> Result<Vec<bool>, DatasetError> {
        let array: &BooleanArray = self.downcast(column, DataType::Boolean)?;
        Ok((0..self.rows - 1).map(|i| array.value(i)).collect())
    }

    /// The rewards without the padding row; float32 rewards are widened.
    fn rewards(&self) -> Result<Vec<f64>, DatasetError> {
        let array = self.get(REWARDS)?;
        let n = self.rows - 1;
        if let Some(r) = array.as_any().downcast_ref::<Float64Array>() {
            Ok(r.values()[..n].to_vec())
        } else if let Some(r) = array.as_any().downcast_ref::<Float32Array>() {
            Ok(r.values()[..n].iter().map(|&x| f64::from(x)).collect())
        } else {
            Err(self.type_error(REWARDS, &DataType::Float64, array.data_type()))
        }
    }

    fn actions(&self, space: &Space) -> Result<Actions, DatasetError> {
        let n = self.rows - 1;
        let out_of_space = |step: usize, action: String| DatasetError::ActionOutOfSpace {
            path: self.path.to_path_buf(),
            step,
            action,
            space: space.to_string(),
        };
        match space {
            Space::Discrete(d) => {
                let array: &Int64Array = self.downcast(ACTIONS, DataType::Int64)?;
                let actions = array.values()[..n].to_vec();
                if let Some(step) = actions.iter().position(|&a| !d.contains(a)) {
                    return Err(out_of_space(step, actions[step].to_string()));
                }
                Ok(Actions::Discrete(actions))
            }
            Space::Box(b) => {
                let (mut values, found) = self.f32_rows(ACTIONS, b.dim())?;
                if found != b.dim() {
                    return Err(DatasetError::ActionWidth {
                        path: self.path.to_path_buf(),
                        expected: b.dim(),
                        found,
                    });
                }
                values.truncate(n * found);
                if let Some(step) = values.chunks(found.max(1)).position(|a| !b.contains(a)) {
                    let a = &values[step * found..(step + 1) * found];
                    return Err(out_of_space(step, format!("{a:?}")));
                }
                Ok(Actions::Continuous { dim: found, values })
            }
        }
    }
}

/// Reads and validates the Arrow file of an episode of `rows - 1` steps.
pub(crate) fn read_episode_file(
    path: &Path,
    rows: usize,
    observation_space: &BoxSpace,
    action_space: &Space,
) -> Result<EpisodeColumns, DatasetError> {
    let batch = read_batch(path)?;
    let cols = Columns {
        path,
        batch: &batch,
        rows: rows.max(1),
    };
    let (observations, width) = cols.f32_rows(OBSERVATIONS, observation_space.dim())?;
    if width != observation_space.dim() {
        return Err(DatasetError::ObservationWidth {
            path: path.to_path_buf(),
            expected: observation_space.dim(),
            found: width,
        });
    }
    Ok(EpisodeColumns {
        observations,
        actions: cols.actions(action_space)?,
        rewards: cols.rewards()?,
        terminations: cols.flags(TERMINATIONS)?,
        truncations: cols.flags(TRUNCATIONS)?,
    })
}
