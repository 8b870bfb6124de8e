//! Plain `.npy` files read as f64, i64 or bool arrays in C order, whatever their numeric
//! dtype or byte order. The header's shape is checked against the bytes stored before any
//! data is read (a truncated file is an error naming it, never a short array), and
//! [`expect_shape`] names the file, the array and the shape wanted.

use std::path::Path;

use npyz::{DType, NpyFile, Order, TypeChar};

use super::ImportError;

/// A dense array in C (row-major) order.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray<T> {
    /// Shape as stored.
    pub shape: Vec<u64>,
    /// Elements in C order.
    pub data: Vec<T>,
}

/// Element types this reader converts to.
trait Element: Sized + Clone {
    fn decode(file: &Path, npy: NpyFile<&[u8]>, d: &DType) -> Result<Vec<Self>, ImportError>;
}

fn dtype_name(d: &DType) -> String {
    match d {
        DType::Plain(ts) => ts.to_string(),
        other => format!("{other:?}"),
    }
}

fn read_err(file: &Path, e: std::io::Error) -> ImportError {
    ImportError::io(file, "reading the array data (truncated or corrupt .npy?)", e)
}

/// Decodes any integer, float or bool dtype as f64.
fn decode_f64(file: &Path, npy: NpyFile<&[u8]>, d: &DType) -> Result<Vec<f64>, ImportError> {
    let DType::Plain(ts) = d else {
        return Err(ImportError::data(
            file,
            "dtype",
            format!("{}, expected a number", dtype_name(d)),
        ));
    };
    let err = |e| read_err(file, e);
    fn wide<T: Into<f64>>(v: Vec<T>) -> Vec<f64> {
        v.into_iter().map(Into::into).collect()
    }
    Ok(match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 4) => wide(npy.into_vec::<f32>().map_err(err)?),
        (TypeChar::Float, 8) => npy.into_vec::<f64>().map_err(err)?,
        (TypeChar::Int, 1) => wide(npy.into_vec::<i8>().map_err(err)?),
        (TypeChar::Int, 2) => wide(npy.into_vec::<i16>().map_err(err)?),
        (TypeChar::Int, 4) => wide(npy.into_vec::<i32>().map_err(err)?),
        (TypeChar::Int, 8) => {
            npy.into_vec::<i64>().map_err(err)?.into_iter().map(|v| v as f64).collect()
        }
        (TypeChar::Uint, 1) => wide(npy.into_vec::<u8>().map_err(err)?),
        (TypeChar::Uint, 2) => wide(npy.into_vec::<u16>().map_err(err)?),
        (TypeChar::Uint, 4) => wide(npy.into_vec::<u32>().map_err(err)?),
        (TypeChar::Uint, 8) => {
            npy.into_vec::<u64>().map_err(err)?.into_iter().map(|v| v as f64).collect()
        }
        (TypeChar::Bool, 1) => npy
            .into_vec::<bool>()
            .map_err(err)?
            .into_iter()
            .map(|v| f64::from(u8::from(v)))
            .collect(),
        _ => {
            return Err(ImportError::data(
                file,
                "dtype",
                format!("{ts}, expected a float, integer or bool dtype"),
            ));
        }
    })
}

impl Element for f64 {
    fn decode(file: &Path, npy: NpyFile<&[u8]>, d: &DType) -> Result<Vec<f64>, ImportError> {
        decode_f64(file, npy, d)
    }
}

impl Element for i64 {
    fn decode(file: &Path, npy: NpyFile<&[u8]>, d: &DType) -> Result<Vec<i64>, ImportError> {
        let v = decode_f64(file, npy, d)?;
        v.iter()
            .map(|&x| {
                (x.fract() == 0.0 && x.abs() < 9.0e15).then_some(x as i64).ok_or_else(|| {
                    ImportError::data(
                        file,
                        "data",
                        format!("value {x} where whole numbers were expected"),
                    )
                })
            })
            .collect()
    }
}

impl Element for bool {
    fn decode(file: &Path, npy: NpyFile<&[u8]>, d: &DType) -> Result<Vec<bool>, ImportError> {
        Ok(decode_f64(file, npy, d)?.into_iter().map(|v| v != 0.0).collect())
    }
}

fn read<T: Element>(path: &Path) -> Result<NdArray<T>, ImportError> {
    let bytes = std::fs::read(path).map_err(|e| ImportError::io(path, "reading", e))?;
    parse(path, &bytes)
}

/// Parses the bytes of a `.npy` file; `file` names it in errors.
fn parse<T: Element>(file: &Path, bytes: &[u8]) -> Result<NdArray<T>, ImportError> {
    let npy = NpyFile::new(bytes)
        .map_err(|e| ImportError::io(file, "not a valid .npy file (truncated header?)", e))?;
    let dtype = npy.dtype();
    let shape = npy.shape().to_vec();
    let item = dtype.num_bytes().unwrap_or(0) as u64;
    let need = shape.iter().try_fold(item, |acc, &d| acc.checked_mul(d));
    if need.is_none_or(|n| n > bytes.len() as u64) {
        return Err(ImportError::data(
            file,
            "data",
            format!(
                "the header's shape {shape:?} of {} needs {} bytes but the file holds {} (truncated?)",
                dtype_name(&dtype),
                need.map_or("too many".to_string(), |n| n.to_string()),
                bytes.len()
            ),
        ));
    }
    let fortran = matches!(npy.order(), Order::Fortran);
    let data = T::decode(file, npy, &dtype)?;
    let data = if fortran { fortran_to_c(data, &shape) } else { data };
    Ok(NdArray { shape, data })
}

/// Reorders Fortran-order data into C order.
fn fortran_to_c<T: Clone>(data: Vec<T>, shape: &[u64]) -> Vec<T> {
    if shape.len() < 2 {
        return data;
    }
    let dims: Vec<usize> = shape.iter().map(|&d| d as usize).collect();
    (0..data.len())
        .map(|c| {
            let (mut rem, mut f, mut stride) = (c, 0usize, 1usize);
            let mut idx = vec![0usize; dims.len()];
            for a in (0..dims.len()).rev() {
                idx[a] = rem % dims[a];
                rem /= dims[a];
            }
            for (a, &i) in idx.iter().enumerate() {
                f += i * stride;
                stride *= dims[a];
            }
            data[f].clone()
        })
        .collect()
}

/// Reads a numeric (or bool) `.npy` file as f64.
pub fn read_f64(path: &Path) -> Result<NdArray<f64>, ImportError> {
    read(path)
}

/// Reads an integer `.npy` file (or floats holding whole numbers) as i64.
pub fn read_i64(path: &Path) -> Result<NdArray<i64>, ImportError> {
    read(path)
}

/// Reads a bool (or numeric, non-zero is true) `.npy` file.
pub fn read_bool(path: &Path) -> Result<NdArray<bool>, ImportError> {
    read(path)
}

/// Checks an array's shape against `expected`, where `None` is any length; the error names
/// the file and the shape wanted, e.g. `expected (N, 63)`.
pub fn expect_shape(
    file: &Path,
    shape: &[u64],
    expected: &[Option<u64>],
    what: &str,
) -> Result<(), ImportError> {
    let ok = shape.len() == expected.len()
        && shape.iter().zip(expected).all(|(s, e)| e.is_none_or(|e| e == *s));
    if ok {
        Ok(())
    } else {
        Err(ImportError::data(file, "shape", format!("{shape:?}, expected {what}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(descr: &str, fortran: bool, shape: &str, data: &[u8]) -> Vec<u8> {
        let mut header = format!(
            "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
            if fortran { "True" } else { "False" }
        );
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(data);
        out
    }

    #[test]
    fn reads_c_and_fortran_order_and_refuses_truncated_data() {
        let vals: Vec<u8> =
            [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let p = Path::new("a.npy");
        let c: NdArray<f64> = parse(p, &npy("<f8", false, "(2, 3)", &vals)).unwrap();
        assert_eq!(c.data, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // Fortran order: element (i, j) is stored at j * 2 + i
        let f: NdArray<f64> = parse(p, &npy("<f8", true, "(2, 3)", &vals)).unwrap();
        assert_eq!(f.data, vec![1.0, 3.0, 5.0, 2.0, 4.0, 6.0]);
        let short = npy("<f8", false, "(2, 3)", &vals[..40]);
        let e = parse::<f64>(p, &short).unwrap_err().to_string();
        assert!(e.starts_with("a.npy:") && e.contains("truncated"), "{e}");
        let i: NdArray<i64> = parse(p, &npy("|u1", false, "(3,)", &[0, 7, 255])).unwrap();
        assert_eq!(i.data, vec![0, 7, 255]);
        let b: NdArray<bool> = parse(p, &npy("|b1", false, "(2,)", &[1, 0])).unwrap();
        assert_eq!(b.data, vec![true, false]);
        assert!(expect_shape(p, &[4, 63], &[None, Some(63)], "(N, 63)").is_ok());
        let e = expect_shape(p, &[4, 62], &[None, Some(63)], "(N, 63)").unwrap_err().to_string();
        assert!(e.contains("a.npy") && e.contains("(N, 63)"), "{e}");
    }
}
