//! The HDF5 access the robomimic and ALOHA readers and writers share, through the
//! `hdf5-metno` binding of the system's libhdf5: numeric tables read as `f64` whatever their
//! stored type, uint8 image stacks read one frame at a time, string, integer and boolean
//! attributes, and every failure named by file, group and dataset.
//!
//! libhdf5 trusts a file's layout: a shape that claims gigabytes is allocated, a corrupt chunk
//! index is followed into memory it does not own. So before any dataset is read its storage is
//! checked against the file ([`H5::check_storage`]): contiguous data must lie inside the file
//! and hold what the shape claims; every chunk of chunked data must sit inside the file at a
//! position of the dataset's grid, and together decompress to no more than deflate can make.

use std::path::{Path, PathBuf};

use hdf5::types::{FixedAscii, TypeDescriptor, VarLenAscii, VarLenUnicode};
use hdf5::{Dataset, File, Group, Location};

use volt_core::episode::{interpolated_row, renormalize_quaternion};

use crate::DatasetError;

/// A numeric dataset read as `f64`: `rows × cols` (a 1-D dataset is one column).
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
    /// Stored as a 1-D dataset `[steps]` (written back the same way).
    pub one_d: bool,
}

impl Table {
    pub fn row(&self, r: usize) -> &[f64] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }

    /// The row at a fractional position, linearly interpolated (clamped to the ends).
    pub fn interpolated(&self, position: f64) -> Vec<f64> {
        interpolated_row(&self.data, self.cols, position)
    }

    /// A table of `rows` rows built from rows.
    pub fn from_rows(cols: usize, rows: impl IntoIterator<Item = Vec<f64>>) -> Table {
        let data: Vec<f64> = rows.into_iter().flatten().collect();
        Table { rows: data.len().checked_div(cols).unwrap_or(0), cols, data, one_d: false }
    }

    /// A 1-D table of one value per step.
    pub fn one_column(values: impl IntoIterator<Item = f64>) -> Table {
        Table { one_d: true, ..Table::from_rows(1, values.into_iter().map(|v| vec![v])) }
    }

    /// The table at resampled steps `(position, rate)`: rows interpolated at each position,
    /// quaternions (`*quat`, 4 columns) made unit again, velocities (`*vel*`) scaled by the
    /// step's rate, since the resampled demo moves that much faster.
    pub fn resampled(&self, key: &str, steps: &[(f64, f64)]) -> Table {
        let is_quat = key.ends_with("quat") && self.cols == 4;
        let is_velocity = key.contains("vel");
        let rows = steps.iter().map(|&(position, rate)| {
            let mut row = self.interpolated(position);
            if is_quat {
                renormalize_quaternion(&mut row);
            }
            if is_velocity {
                row.iter_mut().for_each(|v| *v *= rate);
            }
            row
        });
        Table { one_d: self.one_d, ..Table::from_rows(self.cols, rows) }
    }
}

/// The shape and stored type of a uint8 image stack `[frames, height, width, 3]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageStack {
    pub frames: usize,
    pub height: usize,
    pub width: usize,
}

/// An open HDF5 file and its path, for error messages.
pub struct H5 {
    pub path: PathBuf,
    pub file: File,
    /// The file's size: every stored byte of a dataset lies inside it.
    pub file_bytes: u64,
    /// Datasets whose storage was checked (a chunk index is walked once, not every frame).
    checked: std::sync::Mutex<std::collections::HashSet<String>>,
}

/// Deflate's largest possible ratio (a run of one byte): what a compressed chunk can claim.
const DEFLATE_MAX_RATIO: u64 = 1032;

impl H5 {
    pub fn open(path: &Path) -> Result<Self, DatasetError> {
        hdf5::silence_errors(true);
        let file_bytes =
            std::fs::metadata(path).map_err(|e| DatasetError::file(path, format!("cannot open: {e}")))?.len();
        let file = File::open(path).map_err(|e| DatasetError::file(path, format!("cannot open as HDF5: {e}")))?;
        Ok(H5 { path: path.to_path_buf(), file, file_bytes, checked: Default::default() })
    }

    /// Checks that the dataset at `path` stores what its shape and type claim, inside the file,
    /// before libhdf5 reads any of it.
    pub fn check_storage(&self, dataset: &Dataset, path: &str) -> Result<(), DatasetError> {
        if self.checked.lock().expect("check set").contains(path) {
            return Ok(());
        }
        self.check_unseen_storage(dataset, path)?;
        self.checked.lock().expect("check set").insert(path.to_string());
        Ok(())
    }

    fn check_unseen_storage(&self, dataset: &Dataset, path: &str) -> Result<(), DatasetError> {
        let bad = |problem: String| self.error(path, format!("{problem}; the file is corrupt"));
        let shape = dataset.shape();
        let element_bytes = dataset.dtype().map_err(|e| bad(format!("unreadable type ({e})")))?.size() as u64;
        let elements = shape.iter().try_fold(1u64, |n, &d| n.checked_mul(d as u64));
        let claimed = elements
            .and_then(|n| n.checked_mul(element_bytes))
            .ok_or_else(|| bad(format!("shape {shape:?} of {element_bytes}-byte values overflows")))?;
        if !dataset.is_chunked() {
            if claimed == 0 {
                return Ok(());
            }
            let stored = dataset.storage_size();
            let inside =
                dataset.offset().and_then(|at| at.checked_add(stored)).is_some_and(|end| end <= self.file_bytes);
            if stored < claimed || !inside {
                return Err(bad(format!(
                    "shape {shape:?} claims {claimed} bytes but {stored} are stored{}",
                    if inside { String::new() } else { format!(", not inside the {}-byte file", self.file_bytes) }
                )));
            }
            return Ok(());
        }
        let chunk = dataset.chunk().unwrap_or_default();
        // libhdf5's own rule when it writes: a chunk is no larger than a fixed dimension.
        let max = dataset.space().map(|s| s.maxdims()).unwrap_or_default();
        let fits = chunk.len() == shape.len()
            && max.len() == shape.len()
            && chunk.iter().zip(&max).all(|(&c, m)| c > 0 && m.is_none_or(|m| c <= m.max(1)));
        if !fits {
            return Err(bad(format!("chunk shape {chunk:?} does not fit shape {shape:?}")));
        }
        let grid: u64 = shape.iter().zip(&chunk).map(|(&d, &c)| d.div_ceil(c) as u64).product();
        let count = dataset.num_chunks().ok_or_else(|| bad("its chunk index cannot be read".into()))? as u64;
        if count > grid {
            return Err(bad(format!("{count} chunks stored for a grid of {grid}")));
        }
        let chunk_bytes = chunk.iter().map(|&c| c as u64).product::<u64>() * element_bytes;
        let mut stored = 0u64;
        for index in 0..count as usize {
            let info = dataset.chunk_info(index).ok_or_else(|| bad(format!("chunk {index} cannot be read")))?;
            let on_grid = info.offset.len() == shape.len()
                && info.offset.iter().zip(&shape).zip(&chunk).all(|((&o, &d), &c)| o < d as u64 && o % c as u64 == 0);
            let inside = info.addr.checked_add(info.size).is_some_and(|end| end <= self.file_bytes);
            if !on_grid || !inside || info.size > chunk_bytes.max(1) * DEFLATE_MAX_RATIO {
                return Err(bad(format!(
                    "chunk {index} at {:?} ({} bytes at byte {}) is off the dataset's grid or outside the file",
                    info.offset, info.size, info.addr
                )));
            }
            stored += info.size;
        }
        if claimed > stored.saturating_mul(DEFLATE_MAX_RATIO) + count * chunk_bytes {
            return Err(bad(format!("shape {shape:?} claims {claimed} bytes from {stored} stored")));
        }
        Ok(())
    }

    /// An error about `what` (a group or dataset path inside the file).
    pub fn error(&self, what: &str, message: impl std::fmt::Display) -> DatasetError {
        DatasetError::file(&self.path, format!("{what}: {message}"))
    }

    /// The group at `path` (e.g. `data/demo_0/obs`), or an error saying what the format needs.
    pub fn group(&self, path: &str, needed_for: &str) -> Result<Group, DatasetError> {
        if !self.file.link_exists(path) {
            return Err(self.error(path, format!("no such group; {needed_for}")));
        }
        self.file.group(path).map_err(|e| self.error(path, format!("is not a group ({e}); {needed_for}")))
    }

    pub fn exists(&self, path: &str) -> bool {
        self.file.link_exists(path)
    }

    /// The dataset at `path`, or an error saying what the format needs.
    pub fn dataset(&self, path: &str, needed_for: &str) -> Result<Dataset, DatasetError> {
        if !self.file.link_exists(path) {
            return Err(self.error(path, format!("no such dataset; {needed_for}")));
        }
        self.file.dataset(path).map_err(|e| self.error(path, format!("is not a dataset ({e}); {needed_for}")))
    }

    /// The names of a group's members that are groups (`groups == true`) or datasets, sorted.
    pub fn members(&self, group: &Group, group_path: &str, groups: bool) -> Result<Vec<String>, DatasetError> {
        let mut names = Vec::new();
        for name in group.member_names().map_err(|e| self.error(group_path, format!("cannot list: {e}")))? {
            let is_group = group.group(&name).is_ok();
            if is_group == groups {
                names.push(name);
            }
        }
        Ok(names)
    }

    /// A numeric dataset of rank 1 or 2 as a table of `f64`.
    pub fn table(&self, path: &str, needed_for: &str) -> Result<Table, DatasetError> {
        let dataset = self.dataset(path, needed_for)?;
        self.read_table(&dataset, path)
    }

    pub fn read_table(&self, dataset: &Dataset, path: &str) -> Result<Table, DatasetError> {
        let shape = dataset.shape();
        let (rows, cols, one_d) = match shape[..] {
            [rows] => (rows, 1, true),
            [rows, cols] => (rows, cols, false),
            _ => return Err(self.error(path, format!("has shape {shape:?}; expected [steps] or [steps, values]"))),
        };
        let numeric = matches!(
            stored_type(dataset),
            Some(
                TypeDescriptor::Float(_)
                    | TypeDescriptor::Integer(_)
                    | TypeDescriptor::Unsigned(_)
                    | TypeDescriptor::Boolean
                    | TypeDescriptor::Enum(_)
            )
        );
        if !numeric {
            return Err(self.error(path, "is not numeric; expected floating-point or integer values"));
        }
        self.check_storage(dataset, path)?;
        let data = dataset.read_raw::<f64>().map_err(|e| self.error(path, format!("cannot read: {e}")))?;
        Ok(Table { rows, cols, data, one_d })
    }

    /// The shape of a uint8 image stack, or an error naming what is wrong with it.
    pub fn image_stack(&self, path: &str) -> Result<ImageStack, DatasetError> {
        let dataset = self.dataset(path, "a camera needs its images")?;
        let shape = dataset.shape();
        let [frames, height, width, 3] = shape[..] else {
            return Err(self.error(path, format!("has shape {shape:?}; images must be [frames, height, width, 3]")));
        };
        match stored_type(&dataset) {
            Some(TypeDescriptor::Unsigned(hdf5::types::IntSize::U1)) => {
                self.check_storage(&dataset, path)?;
                Ok(ImageStack { frames, height, width })
            }
            other => Err(self.error(
                path,
                format!(
                    "images are stored as {}; they must be uint8 RGB (convert them with (x * 255).astype(np.uint8))",
                    other.map(|t| t.to_string()).unwrap_or_else(|| "an unknown type".into())
                ),
            )),
        }
    }

    /// The RGB pixels of frame `index` of a uint8 image stack.
    pub fn image(&self, path: &str, index: usize) -> Result<Vec<u8>, DatasetError> {
        let dataset = self.dataset(path, "a camera needs its images")?;
        let frame = dataset
            .read_slice::<u8, _, ndarray::Ix3>((index, .., .., ..))
            .map_err(|e| self.error(path, format!("cannot read frame {index}: {e}")))?;
        Ok(frame.as_standard_layout().iter().copied().collect())
    }

    /// A string attribute of `at` (h5py writes Python strings as variable-length UTF-8).
    pub fn string_attr(&self, at: &Location, what: &str, name: &str) -> Result<Option<String>, DatasetError> {
        if !at.attr_names().map(|n| n.iter().any(|a| a == name)).unwrap_or(false) {
            return Ok(None);
        }
        let attr = at.attr(name).map_err(|e| self.error(what, format!("attribute {name}: {e}")))?;
        if let Ok(s) = attr.read_scalar::<VarLenUnicode>() {
            return Ok(Some(s.as_str().to_string()));
        }
        if let Ok(s) = attr.read_scalar::<VarLenAscii>() {
            return Ok(Some(s.as_str().to_string()));
        }
        if let Ok(s) = attr.read_scalar::<FixedAscii<4096>>() {
            return Ok(Some(s.as_str().to_string()));
        }
        Err(self.error(what, format!("attribute {name} is not a string")))
    }

    /// A numeric attribute of `at` (integers, floats and booleans) as `f64`.
    pub fn number_attr(&self, at: &Location, what: &str, name: &str) -> Result<Option<f64>, DatasetError> {
        if !at.attr_names().map(|n| n.iter().any(|a| a == name)).unwrap_or(false) {
            return Ok(None);
        }
        let attr = at.attr(name).map_err(|e| self.error(what, format!("attribute {name}: {e}")))?;
        if let Ok(b) = attr.read_scalar::<bool>() {
            return Ok(Some(if b { 1.0 } else { 0.0 }));
        }
        attr.read_scalar::<f64>()
            .map(Some)
            .map_err(|e| self.error(what, format!("attribute {name} is not a number: {e}")))
    }

    /// A dataset of strings (robomimic's filter keys: fixed-length byte strings).
    pub fn strings(&self, path: &str) -> Result<Vec<String>, DatasetError> {
        let dataset = self.dataset(path, "a filter key lists demo names")?;
        self.check_storage(&dataset, path)?;
        if let Ok(v) = dataset.read_raw::<FixedAscii<256>>() {
            return Ok(v.iter().map(|s| s.as_str().to_string()).collect());
        }
        if let Ok(v) = dataset.read_raw::<VarLenUnicode>() {
            return Ok(v.iter().map(|s| s.as_str().to_string()).collect());
        }
        dataset
            .read_raw::<VarLenAscii>()
            .map(|v| v.iter().map(|s| s.as_str().to_string()).collect())
            .map_err(|e| self.error(path, format!("is not a list of strings: {e}")))
    }
}

fn stored_type(dataset: &Dataset) -> Option<TypeDescriptor> {
    dataset.dtype().ok()?.to_descriptor().ok()
}

/// Writing: a new file and the datasets and attributes the writers make.
pub struct H5Writer {
    pub path: PathBuf,
    pub file: File,
}

impl H5Writer {
    pub fn create(path: &Path) -> Result<Self, DatasetError> {
        hdf5::silence_errors(true);
        let file = File::create(path).map_err(|e| DatasetError::file(path, format!("cannot create HDF5 file: {e}")))?;
        Ok(H5Writer { path: path.to_path_buf(), file })
    }

    fn error(&self, what: &str, e: impl std::fmt::Display) -> DatasetError {
        DatasetError::file(&self.path, format!("cannot write {what}: {e}"))
    }

    pub fn group(&self, path: &str) -> Result<Group, DatasetError> {
        if self.file.link_exists(path) {
            return self.file.group(path).map_err(|e| self.error(path, e));
        }
        self.file.create_group(path).map_err(|e| self.error(path, e))
    }

    /// A table as a float64 dataset (`[rows]` when it is 1-D, else `[rows, cols]`).
    pub fn table(&self, path: &str, table: &Table) -> Result<(), DatasetError> {
        let shape: Vec<usize> = if table.one_d { vec![table.rows] } else { vec![table.rows, table.cols] };
        let dataset = self.file.new_dataset::<f64>().shape(shape).create(path).map_err(|e| self.error(path, e))?;
        dataset.write_raw(&table.data[..]).map_err(|e| self.error(path, e))
    }

    /// A 1-D dataset of integers.
    pub fn ints(&self, path: &str, values: &[i64]) -> Result<(), DatasetError> {
        let dataset =
            self.file.new_dataset::<i64>().shape([values.len()]).create(path).map_err(|e| self.error(path, e))?;
        dataset.write_raw(values).map_err(|e| self.error(path, e))
    }

    /// A uint8 image stack `[frames, height, width, 3]`, chunked per frame and gzip-compressed.
    pub fn images(&self, path: &str, stack: ImageStack, pixels: &[u8]) -> Result<(), DatasetError> {
        let shape = [stack.frames, stack.height, stack.width, 3];
        let mut builder = self.file.new_dataset::<u8>();
        if stack.frames > 0 {
            builder = builder.chunk([1, stack.height, stack.width, 3]);
            if hdf5::filters::deflate_available() {
                builder = builder.deflate(4);
            }
        }
        let dataset = builder.shape(shape).create(path).map_err(|e| self.error(path, e))?;
        dataset.write_raw(pixels).map_err(|e| self.error(path, e))
    }

    /// A dataset of fixed-length strings (robomimic's filter keys).
    pub fn strings(&self, path: &str, values: &[String]) -> Result<(), DatasetError> {
        let values: Vec<FixedAscii<64>> = values
            .iter()
            .map(|v| FixedAscii::from_ascii(v.as_bytes()).map_err(|e| self.error(path, e)))
            .collect::<Result<_, _>>()?;
        let dataset = self
            .file
            .new_dataset::<FixedAscii<64>>()
            .shape([values.len()])
            .create(path)
            .map_err(|e| self.error(path, e))?;
        dataset.write_raw(&values[..]).map_err(|e| self.error(path, e))
    }

    pub fn string_attr(&self, at: &Location, what: &str, name: &str, value: &str) -> Result<(), DatasetError> {
        let value: VarLenUnicode = value.parse().map_err(|e| self.error(what, e))?;
        at.new_attr::<VarLenUnicode>()
            .create(name)
            .and_then(|a| a.write_scalar(&value))
            .map_err(|e| self.error(&format!("{what} attribute {name}"), e))
    }

    pub fn int_attr(&self, at: &Location, what: &str, name: &str, value: i64) -> Result<(), DatasetError> {
        at.new_attr::<i64>()
            .create(name)
            .and_then(|a| a.write_scalar(&value))
            .map_err(|e| self.error(&format!("{what} attribute {name}"), e))
    }

    pub fn bool_attr(&self, at: &Location, what: &str, name: &str, value: bool) -> Result<(), DatasetError> {
        at.new_attr::<bool>()
            .create(name)
            .and_then(|a| a.write_scalar(&value))
            .map_err(|e| self.error(&format!("{what} attribute {name}"), e))
    }

    /// One camera's images as a uint8 stack `[frames, height, width, 3]`.
    pub fn rgb_images(&self, path: &str, images: &[image::RgbImage]) -> Result<(), DatasetError> {
        let (width, height) = images.first().map(|i| (i.width(), i.height())).unwrap_or((0, 0));
        if let Some(i) = images.iter().position(|i| (i.width(), i.height()) != (width, height)) {
            return Err(DatasetError::file(
                &self.path,
                format!(
                    "{path}: image {i} is {}×{}, earlier ones {width}×{height}; one array needs one size",
                    images[i].width(),
                    images[i].height()
                ),
            ));
        }
        let pixels: Vec<u8> = images.iter().flat_map(|i| i.as_raw().iter().copied()).collect();
        self.images(path, ImageStack { frames: images.len(), height: height as usize, width: width as usize }, &pixels)
    }

    /// Flushes and closes the file.
    pub fn finish(self) -> Result<(), DatasetError> {
        let path = self.path.clone();
        self.file.close().map_err(|e| DatasetError::file(&path, format!("cannot close: {e}")))
    }
}
