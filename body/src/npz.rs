//! Reading and writing the numeric arrays of an SMPL-X style `.npz` archive.
//!
//! Arrays are read whatever their numeric dtype (f32, f64, signed or unsigned integers, either
//! byte order, C or Fortran order) and handed on in C order, so that the model code sees one
//! layout. Writing uses the `zip` that `npyz` re-exports. Besides numeric arrays of any shape
//! (0-d included), 0-d numpy unicode strings (`<UN`) are written and read, as AMASS motion
//! files store their `gender` and `surface_model_type`.

use std::io::{Read, Seek, Write};

use npyz::npz::{NpzArchive, NpzWriter};
use npyz::{DType, TypeChar, WriterBuilder};

use crate::error::{BodyError, Result};

/// A dense array read from an npz, in C (row-major) order.
#[derive(Debug, Clone)]
pub struct Array<T> {
    /// Shape as stored.
    pub shape: Vec<u64>,
    /// Elements in C order.
    pub data: Vec<T>,
}

/// An open npz archive plus the name used in error messages.
pub struct NpzIn<R: Read + Seek> {
    archive: NpzArchive<R>,
    file: String,
}

fn dtype_str(d: &DType) -> String {
    match d {
        DType::Plain(ts) => ts.to_string(),
        other => format!("{other:?}"),
    }
}

/// Numeric kinds we can decode.
enum Kind {
    F32,
    F64,
    I8,
    I16,
    I32,
    I64,
    U8,
    U16,
    U32,
    U64,
}

fn kind_of(d: &DType) -> Option<Kind> {
    let DType::Plain(ts) = d else { return None };
    Some(match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 4) => Kind::F32,
        (TypeChar::Float, 8) => Kind::F64,
        (TypeChar::Int, 1) => Kind::I8,
        (TypeChar::Int, 2) => Kind::I16,
        (TypeChar::Int, 4) => Kind::I32,
        (TypeChar::Int, 8) => Kind::I64,
        (TypeChar::Uint, 1) => Kind::U8,
        (TypeChar::Uint, 2) => Kind::U16,
        (TypeChar::Uint, 4) => Kind::U32,
        (TypeChar::Uint, 8) => Kind::U64,
        _ => return None,
    })
}

/// Reorders Fortran-order data into C order for the given shape.
fn fortran_to_c<T: Clone>(data: Vec<T>, shape: &[u64]) -> Vec<T> {
    if shape.len() < 2 {
        return data;
    }
    let dims: Vec<usize> = shape.iter().map(|&d| d as usize).collect();
    let mut out = data.clone();
    let mut idx = vec![0usize; dims.len()];
    for (c_pos, slot) in out.iter_mut().enumerate() {
        // decompose c_pos into a multi-index (last axis fastest)
        let mut rem = c_pos;
        for a in (0..dims.len()).rev() {
            idx[a] = rem % dims[a];
            rem /= dims[a];
        }
        // fortran offset: first axis fastest
        let mut f_pos = 0usize;
        for a in (0..dims.len()).rev() {
            f_pos = f_pos * dims[a] + idx[a];
        }
        *slot = data[f_pos].clone();
    }
    out
}

impl NpzIn<std::io::BufReader<std::fs::File>> {
    /// Opens an npz file from disk.
    pub fn open(path: &std::path::Path) -> Result<Self> {
        let file = path.display().to_string();
        let archive = NpzArchive::open(path).map_err(|source| BodyError::Io {
            file: file.clone(),
            what: "cannot open as an npz (zip) archive".into(),
            source,
        })?;
        Ok(Self { archive, file })
    }
}

impl<R: Read + Seek> NpzIn<R> {
    /// Wraps an in-memory or other seekable reader; `name` appears in errors.
    pub fn from_reader(reader: R, name: &str) -> Result<Self> {
        let archive = NpzArchive::new(reader).map_err(|source| BodyError::Io {
            file: name.to_string(),
            what: "cannot read as an npz (zip) archive".into(),
            source,
        })?;
        Ok(Self { archive, file: name.to_string() })
    }

    /// The file name used in error messages.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// Whether the archive has an array of this name.
    pub fn has(&self, key: &str) -> bool {
        self.archive.array_names().any(|n| n == key)
    }

    /// Reads a numeric array as f64 (any float or integer dtype); `None` when absent.
    pub fn read_f64(&mut self, key: &str) -> Result<Option<Array<f64>>> {
        self.read_as(key, "a float or integer dtype", |k, npy| {
            Ok(match k {
                Kind::F32 => npy.into_vec::<f32>()?.into_iter().map(f64::from).collect(),
                Kind::F64 => npy.into_vec::<f64>()?,
                Kind::I8 => npy.into_vec::<i8>()?.into_iter().map(f64::from).collect(),
                Kind::I16 => npy.into_vec::<i16>()?.into_iter().map(f64::from).collect(),
                Kind::I32 => npy.into_vec::<i32>()?.into_iter().map(f64::from).collect(),
                Kind::I64 => npy.into_vec::<i64>()?.into_iter().map(|v| v as f64).collect(),
                Kind::U8 => npy.into_vec::<u8>()?.into_iter().map(f64::from).collect(),
                Kind::U16 => npy.into_vec::<u16>()?.into_iter().map(f64::from).collect(),
                Kind::U32 => npy.into_vec::<u32>()?.into_iter().map(f64::from).collect(),
                Kind::U64 => npy.into_vec::<u64>()?.into_iter().map(|v| v as f64).collect(),
            })
        })
    }

    /// Reads a numeric array as f32 (used for the big basis arrays); `None` when absent.
    pub fn read_f32(&mut self, key: &str) -> Result<Option<Array<f32>>> {
        self.read_as(key, "a float or integer dtype", |k, npy| {
            Ok(match k {
                Kind::F32 => npy.into_vec::<f32>()?,
                Kind::F64 => npy.into_vec::<f64>()?.into_iter().map(|v| v as f32).collect(),
                _ => {
                    // integer bases are unusual but harmless: go through f64
                    let tmp: Vec<f64> = match k {
                        Kind::I8 => npy.into_vec::<i8>()?.into_iter().map(f64::from).collect(),
                        Kind::I16 => npy.into_vec::<i16>()?.into_iter().map(f64::from).collect(),
                        Kind::I32 => npy.into_vec::<i32>()?.into_iter().map(f64::from).collect(),
                        Kind::I64 => npy.into_vec::<i64>()?.into_iter().map(|v| v as f64).collect(),
                        Kind::U8 => npy.into_vec::<u8>()?.into_iter().map(f64::from).collect(),
                        Kind::U16 => npy.into_vec::<u16>()?.into_iter().map(f64::from).collect(),
                        Kind::U32 => npy.into_vec::<u32>()?.into_iter().map(f64::from).collect(),
                        _ => npy.into_vec::<u64>()?.into_iter().map(|v| v as f64).collect(),
                    };
                    tmp.into_iter().map(|v| v as f32).collect()
                }
            })
        })
    }

    /// Reads an integer array as i64 (integer dtypes, or floats that hold whole numbers).
    pub fn read_i64(&mut self, key: &str) -> Result<Option<Array<i64>>> {
        let file = self.file.clone();
        let arr = self.read_as(key, "an integer dtype", |k, npy| {
            Ok(match k {
                Kind::I8 => npy.into_vec::<i8>()?.into_iter().map(i64::from).collect(),
                Kind::I16 => npy.into_vec::<i16>()?.into_iter().map(i64::from).collect(),
                Kind::I32 => npy.into_vec::<i32>()?.into_iter().map(i64::from).collect(),
                Kind::I64 => npy.into_vec::<i64>()?,
                Kind::U8 => npy.into_vec::<u8>()?.into_iter().map(i64::from).collect(),
                Kind::U16 => npy.into_vec::<u16>()?.into_iter().map(i64::from).collect(),
                Kind::U32 => npy.into_vec::<u32>()?.into_iter().map(i64::from).collect(),
                Kind::U64 => npy.into_vec::<u64>()?.into_iter().map(|v| v as i64).collect(),
                Kind::F32 | Kind::F64 => {
                    let v: Vec<f64> = match k {
                        Kind::F32 => npy.into_vec::<f32>()?.into_iter().map(f64::from).collect(),
                        _ => npy.into_vec::<f64>()?,
                    };
                    // mark non-integral values with i64::MIN, checked below
                    v.into_iter()
                        .map(
                            |x| {
                                if x.fract() == 0.0 && x.abs() < 9.0e15 {
                                    x as i64
                                } else {
                                    i64::MIN
                                }
                            },
                        )
                        .collect()
                }
            })
        })?;
        if let Some(a) = &arr
            && a.data.contains(&i64::MIN)
        {
            return Err(BodyError::BadValue {
                file,
                key: key.into(),
                reason: "holds non-integer values where indices were expected".into(),
            });
        }
        Ok(arr)
    }

    fn read_as<T: Copy>(
        &mut self,
        key: &str,
        expected: &str,
        decode: impl FnOnce(Kind, npyz::NpyFile<&[u8]>) -> std::io::Result<Vec<T>>,
    ) -> Result<Option<Array<T>>> {
        let file = self.file.clone();
        let Some(bytes) = self.member_bytes(key)? else { return Ok(None) };
        let npy = self.parse_npy(key, &bytes)?;
        let dtype = npy.dtype();
        let Some(kind) = kind_of(&dtype) else {
            return Err(BodyError::BadDtype {
                file,
                key: key.into(),
                expected: expected.into(),
                found: dtype_str(&dtype),
            });
        };
        let shape = npy.shape().to_vec();
        // never trust the header's size: the data must actually be in the member
        let item = match &dtype {
            DType::Plain(ts) => ts.size_field(),
            _ => 0,
        };
        let need = shape.iter().try_fold(item, |acc, &d| acc.checked_mul(d));
        if need.is_none_or(|n| n > bytes.len() as u64) {
            return Err(BodyError::BadShape {
                file,
                key: key.into(),
                expected: format!("a shape whose data fits in the {} bytes stored", bytes.len()),
                found: shape,
            });
        }
        let fortran = matches!(npy.order(), npyz::Order::Fortran);
        let data = decode(kind, npy).map_err(|e| BodyError::Io {
            file: file.clone(),
            what: format!("array `{key}`: reading data"),
            source: e,
        })?;
        let data = if fortran { fortran_to_c(data, &shape) } else { data };
        Ok(Some(Array { shape, data }))
    }

    /// The bytes of the `.npy` member holding `key`; `None` when absent. The member is read
    /// whole, then parsed from memory (element-wise reads through the inflater are slow for
    /// the large bases).
    fn member_bytes(&mut self, key: &str) -> Result<Option<Vec<u8>>> {
        let file = self.file.clone();
        let member = npyz::npz::file_name_from_array_name(key);
        let mut bytes = Vec::new();
        match self.archive.zip_archive().by_name(&member) {
            Ok(mut f) => {
                f.read_to_end(&mut bytes).map_err(|e| BodyError::Io {
                    file: file.clone(),
                    what: format!("array `{key}`: decompressing"),
                    source: e,
                })?;
                Ok(Some(bytes))
            }
            Err(npyz::zip::result::ZipError::FileNotFound) => Ok(None),
            Err(e) => Err(BodyError::Io {
                file,
                what: format!("array `{key}`"),
                source: std::io::Error::other(e.to_string()),
            }),
        }
    }

    /// The numpy dtype string of `key` (`<f8`, `<U5`, ...); `None` when absent.
    pub fn descr(&mut self, key: &str) -> Result<Option<String>> {
        let Some(bytes) = self.member_bytes(key)? else { return Ok(None) };
        let npy = self.parse_npy(key, &bytes)?;
        Ok(Some(dtype_str(&npy.dtype())))
    }

    /// Reads a numpy unicode (`<UN`) or byte (`|SN`) string array; `None` when absent.
    pub fn read_strings(&mut self, key: &str) -> Result<Option<Array<String>>> {
        let file = self.file.clone();
        let Some(bytes) = self.member_bytes(key)? else { return Ok(None) };
        let npy = self.parse_npy(key, &bytes)?;
        let shape = npy.shape().to_vec();
        let dtype = npy.dtype();
        let is_text = matches!(&dtype, DType::Plain(ts)
            if matches!(ts.type_char(), TypeChar::UnicodeStr | TypeChar::ByteStr));
        if !is_text {
            return Err(BodyError::BadDtype {
                file,
                key: key.into(),
                expected: "a unicode (<U) or byte (|S) string dtype".into(),
                found: dtype_str(&dtype),
            });
        }
        let item = dtype.num_bytes().unwrap_or(usize::MAX) as u64;
        let need = shape.iter().try_fold(item, |acc, &d| acc.checked_mul(d));
        if need.is_none_or(|n| n > bytes.len() as u64) {
            return Err(BodyError::BadShape {
                file,
                key: key.into(),
                expected: format!("a shape whose data fits in the {} bytes stored", bytes.len()),
                found: shape,
            });
        }
        let fortran = matches!(npy.order(), npyz::Order::Fortran);
        let data = npy.into_vec::<String>().map_err(|e| BodyError::Io {
            file,
            what: format!("array `{key}`: reading strings"),
            source: e,
        })?;
        let data = if fortran { fortran_to_c(data, &shape) } else { data };
        Ok(Some(Array { shape, data }))
    }

    fn parse_npy<'b>(&self, key: &str, bytes: &'b [u8]) -> Result<npyz::NpyFile<&'b [u8]>> {
        npyz::NpyFile::new(bytes).map_err(|e| BodyError::Io {
            file: self.file.clone(),
            what: format!("array `{key}`: not a valid .npy member"),
            source: e,
        })
    }

    /// Like `read_f64` but a missing key is an error naming the expected shape.
    pub fn require_f64(&mut self, key: &str, expected: &str) -> Result<Array<f64>> {
        self.read_f64(key)?.ok_or_else(|| self.missing(key, expected))
    }

    /// Like `read_f32` but a missing key is an error naming the expected shape.
    pub fn require_f32(&mut self, key: &str, expected: &str) -> Result<Array<f32>> {
        self.read_f32(key)?.ok_or_else(|| self.missing(key, expected))
    }

    /// Like `read_i64` but a missing key is an error naming the expected shape.
    pub fn require_i64(&mut self, key: &str, expected: &str) -> Result<Array<i64>> {
        self.read_i64(key)?.ok_or_else(|| self.missing(key, expected))
    }

    fn missing(&self, key: &str, expected: &str) -> BodyError {
        BodyError::MissingKey {
            file: self.file.clone(),
            key: key.into(),
            expected: expected.into(),
        }
    }
}

/// Writes arrays into an npz archive (deflate-compressed members).
pub struct NpzOut<W: Write + Seek> {
    writer: NpzWriter<W>,
    file: String,
}

impl NpzOut<std::io::BufWriter<std::fs::File>> {
    /// Creates (truncates) an npz file on disk.
    pub fn create(path: &std::path::Path) -> Result<Self> {
        let file = path.display().to_string();
        let writer = NpzWriter::create(path).map_err(|source| BodyError::Io {
            file: file.clone(),
            what: "cannot create".into(),
            source,
        })?;
        Ok(Self { writer, file })
    }
}

impl<W: Write + Seek> NpzOut<W> {
    /// Writes one array with the given shape (`&[]` for a 0-d array); `data` is in C order.
    pub fn array<T: npyz::AutoSerialize>(
        &mut self,
        key: &str,
        shape: &[u64],
        data: impl IntoIterator<Item = T>,
    ) -> Result<()> {
        // serialise into memory first: element-wise writes straight into the deflate stream
        // are an order of magnitude slower
        let mut buf = Vec::new();
        let written = (|| {
            let mut w = npyz::WriteOptions::<T>::new()
                .default_dtype()
                .shape(shape)
                .writer(&mut buf)
                .begin_nd()?;
            w.extend(data)?;
            w.finish()
        })();
        written.map_err(|source| self.io_error(key, source))?;
        self.member(key, &buf)
    }

    /// Writes a 0-d numeric array (numpy `array(value)`).
    pub fn scalar<T: npyz::AutoSerialize>(&mut self, key: &str, value: T) -> Result<()> {
        self.array(key, &[], [value])
    }

    /// Writes a 0-d numpy unicode string (`<UN`, N the number of code points, at least 1),
    /// as `numpy.array("text")` would store it.
    pub fn unicode(&mut self, key: &str, text: &str) -> Result<()> {
        let n = text.chars().count().max(1);
        let mut buf = Vec::new();
        let written = (|| {
            let type_str: npyz::TypeStr =
                format!("<U{n}").parse().map_err(|e| std::io::Error::other(format!("{e}")))?;
            let mut w = npyz::WriteOptions::<str>::new()
                .dtype(DType::Plain(type_str))
                .shape(&[])
                .writer(&mut buf)
                .begin_nd()?;
            w.push(text)?;
            w.finish()
        })();
        written.map_err(|source| self.io_error(key, source))?;
        self.member(key, &buf)
    }

    fn io_error(&self, key: &str, source: std::io::Error) -> BodyError {
        BodyError::Io { file: self.file.clone(), what: format!("writing array `{key}`"), source }
    }

    /// Stores one serialised `.npy` member, deflate-compressed, dated at the zip epoch
    /// (1980-01-01) rather than now, so that the same arrays give the same file.
    fn member(&mut self, key: &str, npy: &[u8]) -> Result<()> {
        let options = npyz::zip::write::FileOptions::default()
            .compression_method(npyz::zip::CompressionMethod::Deflated)
            .last_modified_time(npyz::zip::DateTime::default());
        let zw = self.writer.zip_writer();
        let started = zw.start_file(npyz::npz::file_name_from_array_name(key), options);
        started.map_err(|e| self.io_error(key, std::io::Error::other(e.to_string())))?;
        let wrote = self.writer.zip_writer().write_all(npy);
        wrote.map_err(|source| self.io_error(key, source))
    }

    /// Finishes the archive (writes the zip directory).
    pub fn finish(mut self) -> Result<()> {
        let file = self.file.clone();
        self.writer.zip_writer().finish().map(|_| ()).map_err(|e| BodyError::Io {
            file,
            what: "finishing the zip archive".into(),
            source: std::io::Error::other(e.to_string()),
        })
    }
}
