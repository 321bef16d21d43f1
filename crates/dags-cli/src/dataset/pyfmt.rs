//! The few pieces of CPython behaviour the sequence reader needs to say and parse things exactly
//! as `dags_slam.datasets` does: `repr()` of floats and strings, `float()` of a text field,
//! `str.isspace` / `str.splitlines`, pathlib's normalisation of paths (`Path("a//./b/")` is
//! `a/b`) and its `name` / `stem`, and `OSError.strerror`.

use std::io;
use std::path::{Component, Path, PathBuf};

/// Python's `str.isspace()` for one character: Unicode White_Space plus the four information
/// separators U+001C..U+001F (bidirectional class B/S), which Python counts and Rust does not.
pub fn is_py_space(c: char) -> bool {
    c.is_whitespace() || ('\u{1c}'..='\u{1f}').contains(&c)
}

/// Python's `str.splitlines()`: lines split at \n, \r, \r\n, \v, \f, \x1c, \x1d, \x1e, \x85,
/// U+2028, U+2029, without the terminators; no empty last line after a final terminator.
pub fn split_lines(text: &str) -> Vec<&str> {
    let mut lines = Vec::new();
    let mut start = 0;
    let mut chars = text.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        let is_break = matches!(
            c,
            '\n' | '\r'
                | '\u{0b}'
                | '\u{0c}'
                | '\u{1c}'
                | '\u{1d}'
                | '\u{1e}'
                | '\u{85}'
                | '\u{2028}'
                | '\u{2029}'
        );
        if !is_break {
            continue;
        }
        lines.push(&text[start..i]);
        let mut end = i + c.len_utf8();
        if c == '\r' {
            if let Some(&(j, '\n')) = chars.peek() {
                chars.next();
                end = j + 1;
            }
        }
        start = end;
    }
    if start < text.len() {
        lines.push(&text[start..]);
    }
    lines
}

/// Python's `str.strip()` (no argument).
pub fn py_strip(s: &str) -> &str {
    s.trim_matches(is_py_space)
}

/// Python's `str.split()` (no argument): runs of whitespace separate fields.
pub fn py_split(s: &str) -> Vec<&str> {
    s.split(is_py_space).filter(|f| !f.is_empty()).collect()
}

/// Python's `float(s)` for a field without surrounding whitespace: decimal or scientific
/// notation, `inf` / `infinity` / `nan` in any case with an optional sign, and PEP 515
/// underscores between digits. (Python also accepts non-ASCII decimal digits; this does not.)
pub fn py_float(s: &str) -> Option<f64> {
    if s.contains('_') {
        let bytes = s.as_bytes();
        for (i, &b) in bytes.iter().enumerate() {
            if b == b'_' {
                let before = i > 0 && bytes[i - 1].is_ascii_digit();
                let after = bytes.get(i + 1).is_some_and(u8::is_ascii_digit);
                if !(before && after) {
                    return None;
                }
            }
        }
        return s.replace('_', "").parse().ok();
    }
    s.parse().ok()
}

/// Python's `repr(x)` of a float: the shortest round-trip digits, fixed notation for decimal
/// exponents in [-4, 16), otherwise `d.ddde±XX`; `inf`, `-inf`, `nan`, `-0.0`.
pub fn float_repr(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf".into() } else { "-inf".into() };
    }
    // Rust's `{:e}` prints the shortest round-trip digits: "-1.2345e-7", "1e16".
    let sci = format!("{x:e}");
    let (mantissa, exponent) = sci.split_once('e').unwrap_or((sci.as_str(), "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    let (sign, mantissa) = match mantissa.strip_prefix('-') {
        Some(m) => ("-", m),
        None => ("", mantissa),
    };
    let digits: String = mantissa.chars().filter(|c| *c != '.').collect();
    let point = exponent + 1; // value = 0.<digits> * 10^point
    let n = digits.len() as i32;
    if (-4 < point) && (point <= 16) {
        let body = if point <= 0 {
            format!("0.{}{}", "0".repeat((-point) as usize), digits)
        } else if point >= n {
            format!("{}{}.0", digits, "0".repeat((point - n) as usize))
        } else {
            format!(
                "{}.{}",
                &digits[..point as usize],
                &digits[point as usize..]
            )
        };
        format!("{sign}{body}")
    } else {
        let rest = if n > 1 {
            format!("{}.{}", &digits[..1], &digits[1..])
        } else {
            digits.clone()
        };
        let e_sign = if exponent < 0 { '-' } else { '+' };
        format!("{sign}{rest}e{e_sign}{:02}", exponent.abs())
    }
}

/// Whether Python's `str.isprintable()` holds for `c`, approximated: control characters,
/// separators other than the ASCII space, and the common format characters are not printable.
fn is_py_printable(c: char) -> bool {
    if c == ' ' {
        return true;
    }
    if c.is_control() || is_py_space(c) {
        return false;
    }
    !matches!(c,
        '\u{ad}' | '\u{600}'..='\u{605}' | '\u{61c}' | '\u{6dd}' | '\u{70f}' | '\u{180e}'
        | '\u{200b}'..='\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2060}'..='\u{206f}'
        | '\u{e000}'..='\u{f8ff}' | '\u{feff}' | '\u{fff9}'..='\u{fffb}')
}

/// Python's `repr(s)` of a string: single quotes unless the text has a single quote and no
/// double quote; backslash escapes for quotes, `\\`, `\t`, `\n`, `\r` and unprintable characters.
pub fn str_repr(s: &str) -> String {
    let quote = if s.contains('\'') && !s.contains('"') {
        '"'
    } else {
        '\''
    };
    let mut out = String::with_capacity(s.len() + 2);
    out.push(quote);
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\t' => out.push_str("\\t"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            c if c == quote => {
                out.push('\\');
                out.push(c);
            }
            c if is_py_printable(c) => out.push(c),
            c => {
                let code = c as u32;
                if code < 0x100 {
                    out.push_str(&format!("\\x{code:02x}"));
                } else if code < 0x10000 {
                    out.push_str(&format!("\\u{code:04x}"));
                } else {
                    out.push_str(&format!("\\U{code:08x}"));
                }
            }
        }
    }
    out.push(quote);
    out
}

/// `pathlib.PurePosixPath(path)`: repeated separators collapsed, `.` components and a trailing
/// separator dropped (`./a//b/` is `a/b`), an empty path is `.`; `..` is kept as written.
pub fn pure_path(path: &Path) -> PathBuf {
    let text = path.to_string_lossy();
    let mut out = if text.starts_with("//") && !text.starts_with("///") {
        PathBuf::from("//")
    } else {
        PathBuf::new()
    };
    for component in path.components() {
        match component {
            Component::CurDir => {}
            Component::RootDir if out.as_os_str() == "//" => {}
            other => out.push(other.as_os_str()),
        }
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    out
}

/// `PurePath.name`: the last component (`..` included), empty for `/` and `.`.
pub fn path_name(path: &Path) -> String {
    match pure_path(path).components().next_back() {
        Some(Component::Normal(name)) => name.to_string_lossy().into_owned(),
        Some(Component::ParentDir) => "..".into(),
        _ => String::new(),
    }
}

/// `PurePath.stem` (Python 3.11): the name without its last suffix, where a suffix needs a
/// character before the dot and one after it (`a.b.png` → `a.b`, `.hidden` and `a.` stay).
pub fn path_stem(path: &Path) -> String {
    let name = path_name(path);
    match name.rfind('.') {
        Some(i) if i > 0 && i < name.len() - 1 => name[..i].to_string(),
        _ => name,
    }
}

/// `OSError.strerror`: the system's text of an I/O error without Rust's " (os error N)".
pub fn strerror(err: &io::Error) -> String {
    let text = err.to_string();
    match text.rfind(" (os error ") {
        Some(i) if text.ends_with(')') => text[..i].to_string(),
        _ => text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_repr_matches_python() {
        // Values and texts from CPython 3.11 `repr(float)`.
        let cases = [
            (0.0, "0.0"),
            (-0.0, "-0.0"),
            (1.0, "1.0"),
            (0.02, "0.02"),
            (1e-5, "1e-05"),
            (0.0001, "0.0001"),
            (1e16, "1e+16"),
            (1234567890123456.0, "1234567890123456.0"),
            (1.5e300, "1.5e+300"),
            (-2.5e-7, "-2.5e-07"),
            (1305031102.175304, "1305031102.175304"),
            (5000.0, "5000.0"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
            (f64::NAN, "nan"),
            (0.1 + 0.2, "0.30000000000000004"),
        ];
        for (x, text) in cases {
            assert_eq!(float_repr(x), text, "{x:e}");
        }
    }

    #[test]
    fn str_repr_matches_python() {
        assert_eq!(str_repr("abc"), "'abc'");
        assert_eq!(str_repr("a'b"), "\"a'b\"");
        assert_eq!(str_repr("a'b\""), "'a\\'b\"'");
        assert_eq!(str_repr("x\u{1}y\\"), "'x\\x01y\\\\'");
        assert_eq!(str_repr("\u{feff}1.0"), "'\\ufeff1.0'");
        assert_eq!(str_repr("é"), "'é'");
    }

    #[test]
    fn python_text_rules() {
        assert_eq!(
            split_lines("a\r\nb\rc\nd\u{2028}e\u{1c}f\n"),
            ["a", "b", "c", "d", "e", "f"]
        );
        assert_eq!(split_lines("a\n\nb"), ["a", "", "b"]);
        assert_eq!(py_split(" a\u{1f}b\u{a0} c "), ["a", "b", "c"]);
        assert_eq!(py_float("1_000.5"), Some(1000.5));
        assert_eq!(py_float("1__0"), None);
        assert_eq!(py_float("_1"), None);
        assert_eq!(py_float("1_.5"), None);
        assert_eq!(py_float("1e1_0"), Some(1e10));
        assert_eq!(py_float(".5"), Some(0.5));
        assert_eq!(py_float("1."), Some(1.0));
        assert!(py_float("-Infinity").is_some_and(|v| v == f64::NEG_INFINITY));
        assert!(py_float("nAn").is_some_and(f64::is_nan));
        assert_eq!(py_float("0x10"), None);
    }

    #[test]
    fn pathlib_rules() {
        assert_eq!(pure_path(Path::new("./a//b/./c/")), PathBuf::from("a/b/c"));
        assert_eq!(pure_path(Path::new("")), PathBuf::from("."));
        assert_eq!(pure_path(Path::new("/x/../y")), PathBuf::from("/x/../y"));
        assert_eq!(pure_path(Path::new("//x")), PathBuf::from("//x"));
        assert_eq!(path_name(Path::new("a/b/")), "b");
        assert_eq!(path_name(Path::new("a/..")), "..");
        assert_eq!(path_name(Path::new(".")), "");
        assert_eq!(path_stem(Path::new("rgb/1.5.png")), "1.5");
        assert_eq!(path_stem(Path::new("rgb/.hidden")), ".hidden");
        assert_eq!(path_stem(Path::new("rgb/a.")), "a.");
        assert_eq!(path_stem(Path::new("rgb/..png")), ".");
    }
}
