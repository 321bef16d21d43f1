//! Line-oriented TUM text files (`rgb.txt`, `depth.txt`, `groundtruth.txt`, trajectories), as
//! `dags_slam.datasets.textfiles` reads them.
//!
//! Parsing follows the TUM RGB-D tools (`associate.py`'s `read_file_list`): `#` starts a comment
//! line, commas and tabs count as spaces, blank lines are skipped; lines are numbered from 1 the
//! way Python's `str.splitlines` counts them. A line that does not have the expected fields is an
//! error naming the file and line (`<file>:<line>: ...`), never dropped.

use std::path::{Path, PathBuf};

use super::pyfmt::{py_float, py_split, py_strip, split_lines, str_repr, strerror};
use crate::error::{EdgeError, EdgeResult};

/// The error of line `line` of `path`, displayed `<path>:<line>: <reason>` (the `path` of the
/// [`EdgeError::File`] is `<path>:<line>`).
pub fn line_error(path: &Path, line: usize, reason: impl ToString) -> EdgeError {
    EdgeError::file(PathBuf::from(format!("{}:{line}", path.display())), reason)
}

/// `(line_number, fields)` of each data line of a TUM text file (1-based line numbers).
pub fn read_lines(path: &Path) -> EdgeResult<Vec<(usize, Vec<String>)>> {
    if !path.is_file() {
        let what = if path.exists() {
            "is not a file"
        } else {
            "file not found"
        };
        return Err(EdgeError::file(path, what));
    }
    let data = std::fs::read(path).map_err(|err| {
        EdgeError::file(path, format!("cannot read text file ({})", strerror(&err)))
    })?;
    let text = std::str::from_utf8(&data).map_err(|err| {
        let start = err.valid_up_to();
        let line = data[..start].iter().filter(|&&b| b == b'\n').count() + 1;
        line_error(path, line, format!("not UTF-8 text (byte {start})"))
    })?;
    let mut rows = Vec::new();
    for (index, line) in split_lines(text).into_iter().enumerate() {
        let stripped = py_strip(line);
        if stripped.is_empty() || stripped.starts_with('#') {
            continue;
        }
        let cleaned = stripped.replace([',', '\t'], " ");
        let fields = py_split(&cleaned).into_iter().map(String::from).collect();
        rows.push((index + 1, fields));
    }
    Ok(rows)
}

/// `field` as a finite number, or an error naming file, line and field (`what`).
pub fn parse_float(path: &Path, line: usize, field: &str, what: &str) -> EdgeResult<f64> {
    let Some(value) = py_float(field) else {
        return Err(line_error(
            path,
            line,
            format!("{what} is not a number: {}", str_repr(field)),
        ));
    };
    if !value.is_finite() {
        return Err(line_error(
            path,
            line,
            format!("{what} is not finite: {}", str_repr(field)),
        ));
    }
    Ok(value)
}

/// An image list (`timestamp filename` per line) as `(line, timestamp, filename)`.
pub fn read_stamped_files(path: &Path) -> EdgeResult<Vec<(usize, f64, String)>> {
    let mut rows = Vec::new();
    for (line, fields) in read_lines(path)? {
        if fields.len() != 2 {
            return Err(line_error(
                path,
                line,
                format!(
                    "expected 'timestamp filename', got {} field(s)",
                    fields.len()
                ),
            ));
        }
        let stamp = parse_float(path, line, &fields[0], "timestamp")?;
        rows.push((line, stamp, fields[1].clone()));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testdir::TestDir;

    #[test]
    fn comments_separators_and_line_numbers() {
        let dir = TestDir::new("text_lines");
        let path = dir.write(
            "rgb.txt",
            "# colour images\n# timestamp filename\n\n1.0 rgb/a.png\n 2.5,rgb/b.png \r\n3\trgb/c.png\n",
        );
        let rows = read_stamped_files(&path).unwrap();
        assert_eq!(
            rows,
            vec![
                (4, 1.0, "rgb/a.png".to_string()),
                (5, 2.5, "rgb/b.png".to_string()),
                (6, 3.0, "rgb/c.png".to_string()),
            ]
        );
    }

    #[test]
    fn bad_lines_name_file_and_line() {
        let dir = TestDir::new("text_bad");
        let path = dir.write("rgb.txt", "1.0 a.png\n\n2.0 b.png extra\n");
        let err = read_stamped_files(&path).unwrap_err().to_string();
        assert_eq!(
            err,
            format!(
                "{}:3: expected 'timestamp filename', got 3 field(s)",
                path.display()
            )
        );
        let path = dir.write("depth.txt", "# x\nabc d.png\n");
        let err = read_stamped_files(&path).unwrap_err().to_string();
        assert_eq!(
            err,
            format!("{}:2: timestamp is not a number: 'abc'", path.display())
        );
        let path = dir.write("nan.txt", "nan d.png\n");
        let err = read_stamped_files(&path).unwrap_err().to_string();
        assert_eq!(
            err,
            format!("{}:1: timestamp is not finite: 'nan'", path.display())
        );
        let path = dir.write_bytes("latin.txt", b"1.0 a.png\n2.0 \xe9.png\n");
        let err = read_lines(&path).unwrap_err().to_string();
        assert_eq!(
            err,
            format!("{}:2: not UTF-8 text (byte 14)", path.display())
        );
        let missing = dir.path().join("none.txt");
        let err = read_lines(&missing).unwrap_err().to_string();
        assert_eq!(err, format!("{}: file not found", missing.display()));
        let err = read_lines(dir.path()).unwrap_err().to_string();
        assert_eq!(err, format!("{}: is not a file", dir.path().display()));
    }
}
