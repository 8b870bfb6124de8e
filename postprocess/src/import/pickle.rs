//! Safe reading of Python pickles as plain data: lists, tuples, dicts, strings, numbers,
//! booleans and None. The opcode stream is walked first and any opcode that names or calls a
//! class or function (`GLOBAL`, `STACK_GLOBAL`, `INST`, `OBJ`, `NEWOBJ`, `REDUCE`, `BUILD`,
//! persistent ids, extension codes, out-of-band buffers) is refused with its byte offset, so
//! nothing in the file is ever executed or rebuilt; `serde-pickle` (with
//! `replace_unresolved_globals` off) then builds the values. The accessors below take the
//! shapes the LINGO release uses and name the file and key when a value is of another kind.

use std::path::Path;

use serde_pickle::{DeOptions, HashableValue, Value};

use super::ImportError;

/// Reads a pickle file into a plain value; a class or function reference is refused.
pub fn read(path: &Path) -> Result<Value, ImportError> {
    let bytes = std::fs::read(path).map_err(|e| ImportError::io(path, "reading", e))?;
    parse(path, &bytes)
}

/// Parses pickle bytes; `file` names them in errors.
pub fn parse(file: &Path, bytes: &[u8]) -> Result<Value, ImportError> {
    check_opcodes(bytes)
        .map_err(|what| ImportError::Pickle { file: file.display().to_string(), what })?;
    serde_pickle::value_from_slice(bytes, DeOptions::new()).map_err(|e| {
        let what = match e {
            serde_pickle::Error::Syntax(serde_pickle::ErrorCode::UnresolvedGlobal) => {
                "it refers to a Python class or function (a global such as numpy arrays or \
                 os.system); only lists, dicts, strings, numbers, booleans and None are read"
                    .to_string()
            }
            other => other.to_string(),
        };
        ImportError::Pickle { file: file.display().to_string(), what }
    })
}

/// How an opcode's argument is laid out in the stream.
enum Arg {
    /// No argument.
    None,
    /// `n` fixed bytes.
    Fixed(usize),
    /// `n` newline-terminated lines.
    Lines(usize),
    /// A little-endian length of `n` bytes, then that many bytes.
    Counted(usize),
}

/// The argument layout of a data opcode; `Err` with the opcode's name for one that refers
/// to code (classes, functions, persistent objects) or is unknown.
fn opcode(op: u8) -> Result<Arg, String> {
    let code = |name: &str| Err(format!("opcode {name} refers to a Python class or function"));
    Ok(match op {
        b'(' | b'.' | b'0' | b'1' | b'2' | b'N' | b'a' | b'd' | b'}' | b'e' | b'l' | b']'
        | b's' | b't' | b')' | b'u' | 0x85 | 0x86 | 0x87 | 0x88 | 0x89 | 0x8f | 0x90 | 0x91
        | 0x94 => Arg::None,
        b'I' | b'L' | b'F' | b'S' | b'V' | b'g' | b'p' => Arg::Lines(1),
        b'K' | b'h' | b'q' | 0x80 => Arg::Fixed(1),
        b'M' => Arg::Fixed(2),
        b'J' | b'j' | b'r' => Arg::Fixed(4),
        b'G' | 0x95 => Arg::Fixed(8),
        b'U' | b'C' | 0x8c | 0x8a => Arg::Counted(1),
        b'T' | b'X' | b'B' | 0x8b => Arg::Counted(4),
        0x8d | 0x8e | 0x96 => Arg::Counted(8),
        b'c' => return code("GLOBAL"),
        0x93 => return code("STACK_GLOBAL"),
        b'i' => return code("INST"),
        b'o' => return code("OBJ"),
        0x81 => return code("NEWOBJ"),
        0x92 => return code("NEWOBJ_EX"),
        b'R' => return code("REDUCE"),
        b'b' => return code("BUILD"),
        b'P' | b'Q' => return code("PERSID"),
        0x82..=0x84 => return code("EXT"),
        0x97 | 0x98 => {
            return Err("opcode NEXT_BUFFER/READONLY_BUFFER (out-of-band data) is not read".into());
        }
        other => return Err(format!("unknown opcode 0x{other:02x}")),
    })
}

/// Walks the opcode stream up to `STOP` and refuses any opcode that is not plain data,
/// naming it and its byte offset.
fn check_opcodes(bytes: &[u8]) -> Result<(), String> {
    let mut pos = 0usize;
    let short = |at: usize| format!("the stream ends inside the opcode at byte {at} (truncated?)");
    while let Some(&op) = bytes.get(pos) {
        let at = pos;
        let arg = opcode(op).map_err(|e| {
            // name the global for GLOBAL ("module name"), the usual attack
            let lines = (op == b'c').then(|| {
                let rest = &bytes[at + 1..];
                let text: String =
                    String::from_utf8_lossy(&rest[..rest.len().min(80)]).into_owned();
                text.split('\n').take(2).collect::<Vec<_>>().join(".")
            });
            match lines {
                Some(name) => format!("{e} ('{name}') at byte {at}"),
                None => format!("{e} at byte {at}"),
            }
        })?;
        pos += 1;
        match arg {
            Arg::None => {}
            Arg::Fixed(n) => pos += n,
            Arg::Lines(n) => {
                for _ in 0..n {
                    let nl = bytes[pos.min(bytes.len())..]
                        .iter()
                        .position(|&b| b == b'\n')
                        .ok_or_else(|| short(at))?;
                    pos += nl + 1;
                }
            }
            Arg::Counted(n) => {
                let len = bytes.get(pos..pos + n).ok_or_else(|| short(at))?;
                let len = len.iter().rev().fold(0u64, |acc, &b| (acc << 8) | u64::from(b));
                pos = usize::try_from(len)
                    .ok()
                    .and_then(|l| (pos + n).checked_add(l))
                    .ok_or_else(|| short(at))?;
            }
        }
        if pos > bytes.len() {
            return Err(short(at));
        }
        if op == b'.' {
            return Ok(());
        }
    }
    Err("no STOP opcode: not a whole pickle (truncated?)".into())
}

/// A short name of a value's kind, for errors.
pub fn kind(v: &Value) -> &'static str {
    match v {
        Value::None => "None",
        Value::Bool(_) => "a bool",
        Value::I64(_) | Value::Int(_) => "an int",
        Value::F64(_) => "a float",
        Value::Bytes(_) => "bytes",
        Value::String(_) => "a string",
        Value::List(_) => "a list",
        Value::Tuple(_) => "a tuple",
        Value::Set(_) | Value::FrozenSet(_) => "a set",
        Value::Dict(_) => "a dict",
    }
}

/// The value under string key `key` of a dict.
pub fn get<'a>(file: &Path, v: &'a Value, key: &str) -> Result<&'a Value, ImportError> {
    let Value::Dict(map) = v else {
        return Err(ImportError::data(
            file,
            key,
            format!("the pickle holds {}, expected a dict", kind(v)),
        ));
    };
    map.get(&HashableValue::String(key.to_string()))
        .ok_or_else(|| ImportError::data(file, key, "missing from the dict"))
}

/// The items of a list or tuple.
pub fn list<'a>(file: &Path, key: &str, v: &'a Value) -> Result<&'a [Value], ImportError> {
    match v {
        Value::List(items) | Value::Tuple(items) => Ok(items),
        other => Err(ImportError::data(file, key, format!("{}, expected a list", kind(other)))),
    }
}

/// An integer (a bool counts as 0/1).
pub fn int(file: &Path, key: &str, v: &Value) -> Result<i64, ImportError> {
    match v {
        Value::I64(i) => Ok(*i),
        Value::Bool(b) => Ok(i64::from(*b)),
        Value::F64(f) if f.fract() == 0.0 && f.abs() < 9.0e15 => Ok(*f as i64),
        other => Err(ImportError::data(file, key, format!("{}, expected an int", kind(other)))),
    }
}

/// A truth value (bool, or a number: non-zero is true; None is false).
pub fn truth(file: &Path, key: &str, v: &Value) -> Result<bool, ImportError> {
    match v {
        Value::Bool(b) => Ok(*b),
        Value::I64(i) => Ok(*i != 0),
        Value::F64(f) => Ok(*f != 0.0),
        Value::None => Ok(false),
        other => Err(ImportError::data(file, key, format!("{}, expected a bool", kind(other)))),
    }
}

/// A string.
pub fn string(file: &Path, key: &str, v: &Value) -> Result<String, ImportError> {
    match v {
        Value::String(s) => Ok(s.clone()),
        Value::Bytes(b) => Ok(String::from_utf8_lossy(b).into_owned()),
        other => Err(ImportError::data(file, key, format!("{}, expected a string", kind(other)))),
    }
}

/// A string, or a list of strings (the first and the rest): a text and its variants.
pub fn texts(file: &Path, key: &str, v: &Value) -> Result<Vec<String>, ImportError> {
    match v {
        Value::List(items) | Value::Tuple(items) => {
            items.iter().map(|i| string(file, key, i)).collect()
        }
        other => Ok(vec![string(file, key, other)?]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_values_are_read_and_globals_refused() {
        // protocol 2: {'a': [1, 'x']}
        let ok = b"\x80\x02}q\x00X\x01\x00\x00\x00aq\x01]q\x02(K\x01X\x01\x00\x00\x00xq\x03es.";
        let p = Path::new("t.pkl");
        let v = parse(p, ok).unwrap();
        let a = list(p, "a", get(p, &v, "a").unwrap()).unwrap();
        assert_eq!(int(p, "a", &a[0]).unwrap(), 1);
        assert_eq!(string(p, "a", &a[1]).unwrap(), "x");
        // protocol 0: os.system('true') via GLOBAL + REDUCE
        let evil = b"cos\nsystem\n(S'true'\ntR.";
        let e = parse(p, evil).unwrap_err().to_string();
        assert!(e.starts_with("t.pkl: pickle refused") && e.contains("class or function"), "{e}");
        assert!(e.contains("GLOBAL") && e.contains("('os.system') at byte 0"), "{e}");
        // INST builds an object without GLOBAL (serde-pickle alone would give an empty dict)
        let inst = b"(ios\nsystem\n.";
        let e = parse(p, inst).unwrap_err().to_string();
        assert!(e.contains("INST") && e.contains("byte 1"), "{e}");
        // a plain object: protocol 2 NEWOBJ + BUILD of a class (empty dict alone otherwise)
        let obj = b"\x80\x02c__main__\nC\nq\x00)\x81q\x01}q\x02b.";
        assert!(parse(p, obj).unwrap_err().to_string().contains("('__main__.C')"));
        // a cut stream
        let e = parse(p, &ok[..ok.len() - 6]).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
    }
}
