//! What receives the recorded rows: a [`Recorder`] learns the column names first
//! (`Plan::columns`), then gets one row per communication point. The `.npy` writer (the
//! signals of a result folder), the CSV writer (for people) and the metrics post-processor
//! (`super::metrics`) are recorders; [`Recorders`] feeds several.

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

use super::Grid;

pub trait Recorder {
    /// Called once before the first row; Err if the recorder cannot work with these columns.
    fn begin(&mut self, columns: &[String], grid: &Grid) -> Result<(), String>;
    fn row(&mut self, values: &[f64]) -> io::Result<()>;
    /// After the last row (also after a failure).
    fn finish(&mut self) -> io::Result<()>;
}

/// Several recorders as one.
#[derive(Default)]
pub struct Recorders<'a>(pub Vec<&'a mut dyn Recorder>);

impl Recorder for Recorders<'_> {
    fn begin(&mut self, columns: &[String], grid: &Grid) -> Result<(), String> {
        self.0.iter_mut().try_for_each(|r| r.begin(columns, grid))
    }
    fn row(&mut self, values: &[f64]) -> io::Result<()> {
        self.0.iter_mut().try_for_each(|r| r.row(values))
    }
    fn finish(&mut self) -> io::Result<()> {
        self.0.iter_mut().try_for_each(|r| r.finish())
    }
}

/// CSV: a header of the column names, one line per row, floats in shortest round-trip form,
/// NaN as an empty field.
pub struct CsvRecorder<W: Write> {
    out: W,
    line: String,
}

impl<W: Write> CsvRecorder<W> {
    pub fn new(out: W) -> Self {
        CsvRecorder { out, line: String::new() }
    }
}

impl<W: Write> Recorder for CsvRecorder<W> {
    fn begin(&mut self, columns: &[String], _grid: &Grid) -> Result<(), String> {
        writeln!(self.out, "{}", columns.join(",")).map_err(|e| format!("writing the CSV: {e}"))
    }
    fn row(&mut self, values: &[f64]) -> io::Result<()> {
        use std::fmt::Write as _;
        self.line.clear();
        for (i, x) in values.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            if !x.is_nan() {
                let _ = write!(self.line, "{x:?}");
            }
        }
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes())
    }
    fn finish(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// The length of the `.npy` header (magic, version, length, dictionary, padding): a
/// multiple of 64 with room for any row count, so the final count is written in place.
const NPY_HEADER: usize = 128;

/// A `.npy` file (format 1.0) of little-endian f64, rows × columns, C order. The header is
/// written first with 0 rows and rewritten with the row count on finish.
pub struct NpyRecorder {
    out: BufWriter<File>,
    columns: usize,
    rows: usize,
    bytes: Vec<u8>,
}

/// The `.npy` 1.0 header of a (rows, columns) `<f8` array, padded to [`NPY_HEADER`] bytes.
pub fn npy_header(rows: usize, columns: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {columns}), }}");
    let mut h = b"\x93NUMPY\x01\x00".to_vec();
    let len = NPY_HEADER - 10;
    h.extend_from_slice(&(len as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h.resize(NPY_HEADER - 1, b' ');
    h.push(b'\n');
    h
}

impl NpyRecorder {
    pub fn create(path: &Path) -> io::Result<NpyRecorder> {
        let file =
            File::create(path).map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        Ok(NpyRecorder {
            out: BufWriter::with_capacity(1 << 20, file),
            columns: 0,
            rows: 0,
            bytes: Vec::new(),
        })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }
}

impl Recorder for NpyRecorder {
    fn begin(&mut self, columns: &[String], _grid: &Grid) -> Result<(), String> {
        self.columns = columns.len();
        self.out.write_all(&npy_header(0, self.columns)).map_err(|e| format!("writing the signals: {e}"))
    }
    fn row(&mut self, values: &[f64]) -> io::Result<()> {
        self.bytes.clear();
        for x in values {
            self.bytes.extend_from_slice(&x.to_le_bytes());
        }
        self.rows += 1;
        self.out.write_all(&self.bytes)
    }
    fn finish(&mut self) -> io::Result<()> {
        self.out.flush()?;
        let file = self.out.get_mut();
        file.seek(SeekFrom::Start(0))?;
        file.write_all(&npy_header(self.rows, self.columns))?;
        file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned_and_parsable() {
        let h = npy_header(200_001, 37);
        assert_eq!(h.len(), NPY_HEADER);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        assert_eq!(u16::from_le_bytes([h[8], h[9]]) as usize, NPY_HEADER - 10);
        let text = std::str::from_utf8(&h[10..]).unwrap();
        assert!(text.starts_with("{'descr': '<f8', 'fortran_order': False, 'shape': (200001, 37), }"));
        assert!(text.ends_with(" \n"));
        assert_eq!(npy_header(usize::MAX, usize::MAX).len(), NPY_HEADER);
    }

    #[test]
    fn csv_rows_leave_nan_empty() {
        let mut out = Vec::new();
        {
            let mut csv = CsvRecorder::new(&mut out);
            let grid = Grid { start: 0.0, stop: 1.0, step: 1.0 };
            csv.begin(&["t".into(), "a.y".into()], &grid).unwrap();
            csv.row(&[0.0, 0.1]).unwrap();
            csv.row(&[1.0, f64::NAN]).unwrap();
            csv.finish().unwrap();
        }
        assert_eq!(String::from_utf8(out).unwrap(), "t,a.y\n0.0,0.1\n1.0,\n");
    }
}
