//! Numeric tables from files: `.csv` (an optional header row), `.npy` (2-D, float32 or
//! float64, C order) or `.json` (a list of rows). One row per frame.

use std::path::Path;

use crate::DatasetError;

/// A row-major table of numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix {
    pub width: usize,
    pub data: Vec<f64>,
}

impl Matrix {
    pub fn rows(&self) -> usize {
        self.data.len().checked_div(self.width).unwrap_or(0)
    }

    /// The table without column `k`, and that column.
    pub fn split_column(&self, k: usize) -> (Matrix, Vec<f64>) {
        let column = self.data.chunks(self.width).map(|row| row[k]).collect();
        let rest = self
            .data
            .chunks(self.width)
            .flat_map(|row| row.iter().enumerate().filter(|(i, _)| *i != k))
            .map(|(_, v)| *v);
        (Matrix { width: self.width - 1, data: rest.collect() }, column)
    }
}

/// Reads a table, choosing the format by the file's extension.
pub fn read_matrix(path: &Path) -> Result<Matrix, DatasetError> {
    let extension = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let matrix = match extension.as_str() {
        "csv" => read_csv(path),
        "npy" => read_npy(path),
        "json" => read_json(path),
        _ => Err(format!("unknown extension \"{extension}\"; give a .csv, .npy or .json file")),
    }
    .map_err(|problem| DatasetError::file(path, problem))?;
    if matrix.width == 0 || matrix.rows() == 0 {
        return Err(DatasetError::file(path, "holds no numbers"));
    }
    Ok(matrix)
}

fn rows_to_matrix(rows: Vec<Vec<f64>>) -> Result<Matrix, String> {
    let width = rows.first().map_or(0, Vec::len);
    if let Some((i, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != width) {
        return Err(format!("row {} has {} values, but the first row has {width}", i + 1, row.len()));
    }
    Ok(Matrix { width, data: rows.into_iter().flatten().collect() })
}

fn read_csv(path: &Path) -> Result<Matrix, String> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| format!("cannot read: {e}"))?;
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(|e| format!("line {}: {e}", i + 1))?;
        let parsed: Result<Vec<f64>, _> = record.iter().map(str::parse::<f64>).collect();
        match parsed {
            Ok(row) => rows.push(row),
            Err(_) if i == 0 => continue, // a header row
            Err(_) => return Err(format!("line {}: not all values are numbers", i + 1)),
        }
    }
    rows_to_matrix(rows)
}

fn read_json(path: &Path) -> Result<Matrix, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read: {e}"))?;
    let rows: Vec<Vec<f64>> =
        serde_json::from_str(&text).map_err(|e| format!("expected a list of rows of numbers: {e}"))?;
    rows_to_matrix(rows)
}

fn read_npy(path: &Path) -> Result<Matrix, String> {
    let (shape, data) = npy_array(path)?;
    let width = match shape.as_slice() {
        [_, width] => *width,
        [_] => 1,
        other => return Err(format!("the array has shape {other:?}; expected 2-D [frames, columns]")),
    };
    Ok(Matrix { width, data })
}

/// An n-dimensional `.npy` array of float64 or float32 (C order): its shape and values.
pub fn read_npy_array(path: &Path) -> Result<(Vec<usize>, Vec<f64>), DatasetError> {
    npy_array(path).map_err(|e| DatasetError::file(path, e))
}

fn npy_array(path: &Path) -> Result<(Vec<usize>, Vec<f64>), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
    let file = npyz::NpyFile::new(&bytes[..]).map_err(|e| format!("not a .npy file: {e}"))?;
    let shape: Vec<usize> = file.shape().iter().map(|&d| d as usize).collect();
    if file.order() != npyz::Order::C {
        return Err("the array is in Fortran order; save it with np.ascontiguousarray".into());
    }
    let data: Vec<f64> = match file.dtype() {
        npyz::DType::Plain(t) if t.to_string() == "<f8" => file.into_vec::<f64>().map_err(|e| e.to_string())?,
        npyz::DType::Plain(t) if t.to_string() == "<f4" => {
            file.into_vec::<f32>().map_err(|e| e.to_string())?.into_iter().map(f64::from).collect()
        }
        other => return Err(format!("the array's dtype is {}; expected float64 or float32", other.descr())),
    };
    debug_assert_eq!(data.len(), shape.iter().product::<usize>());
    Ok((shape, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy_f64(rows: usize, cols: usize, values: &[f64]) -> Vec<u8> {
        let header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
        let padding = 64 - (10 + header.len() + 1) % 64;
        let header = format!("{header}{}\n", " ".repeat(padding));
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend((header.len() as u16).to_le_bytes());
        bytes.extend(header.as_bytes());
        for v in values {
            bytes.extend(v.to_le_bytes());
        }
        bytes
    }

    #[test]
    fn reads_the_three_formats_alike() {
        let dir = tempfile::tempdir().unwrap();
        let expected = Matrix { width: 2, data: vec![1.0, 2.0, 3.5, -4.0] };
        let csv = dir.path().join("t.csv");
        std::fs::write(&csv, "x, y\n1,2\n3.5,-4\n").unwrap();
        let json = dir.path().join("t.json");
        std::fs::write(&json, "[[1,2],[3.5,-4]]").unwrap();
        let npy = dir.path().join("t.npy");
        std::fs::write(&npy, npy_f64(2, 2, &expected.data)).unwrap();
        for path in [csv, json, npy] {
            assert_eq!(read_matrix(&path).unwrap(), expected, "{}", path.display());
        }
        let (rest, column) = expected.split_column(0);
        assert_eq!((rest.data, column), (vec![2.0, -4.0], vec![1.0, 3.5]));
    }

    #[test]
    fn bad_tables_name_the_problem() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            ("a.csv", "1,2\n3\n", "row 2 has 1 values"),
            ("b.csv", "1,2\nx,y\n", "line 2: not all values are numbers"),
            ("c.json", "{\"a\": 1}", "list of rows"),
            ("d.txt", "1", "unknown extension"),
            ("e.npy", "not numpy", "not a .npy file"),
            ("f.csv", "", "holds no numbers"),
        ];
        for (name, content, expected) in cases {
            let path = dir.path().join(name);
            std::fs::write(&path, content).unwrap();
            let message = read_matrix(&path).unwrap_err().to_string();
            assert!(message.contains(name) && message.contains(expected), "{message}");
        }
    }
}
