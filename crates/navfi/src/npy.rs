//! NumPy `.npy` arrays of floats (`<f4` or `<f8`, C order, format versions 1 to 3), read for
//! `navfi import --guard-profile`: the format is a magic string, a Python-dict header and
//! the raw little-endian values.

/// A read array: its shape and its values in row-major order, as f32.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    /// The dimensions.
    pub shape: Vec<usize>,
    /// The values (f8 arrays rounded to f32).
    pub values: Vec<f32>,
}

/// Reads an `.npy` file's bytes. Errors say what is wrong: not an .npy file, a header that
/// does not parse, a type other than little-endian f4 or f8, Fortran order, a cut file.
pub fn read(bytes: &[u8]) -> Result<Array, String> {
    let magic = b"\x93NUMPY";
    if !bytes.starts_with(magic) || bytes.len() < 10 {
        return Err("not a NumPy .npy file (no \\x93NUMPY magic)".into());
    }
    let major = bytes[6];
    let (length, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        other => return Err(format!(".npy format version {other}: navfi reads 1 to 3")),
    };
    let header = bytes
        .get(start..start + length)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or("the .npy header is cut or not text")?;
    let field = |key: &str| -> Result<&str, String> {
        let at = header
            .find(&format!("'{key}'"))
            .ok_or(format!("the .npy header has no '{key}'"))?;
        let rest = header[at + key.len() + 2..].trim_start();
        Ok(rest.strip_prefix(':').unwrap_or(rest).trim_start())
    };
    let descr = field("descr")?;
    let descr = descr
        .strip_prefix('\'')
        .and_then(|d| d.split('\'').next())
        .ok_or("the .npy header's descr is not a quoted type")?;
    let width = match descr {
        "<f4" => 4,
        "<f8" => 8,
        other => {
            return Err(format!(
                "the array's type is {other}; navfi reads little-endian float32 (<f4) or float64 (<f8)"
            ));
        }
    };
    if field("fortran_order")?.starts_with("True") {
        return Err(
            "the array is in Fortran order; save it in C order (np.ascontiguousarray)".into(),
        );
    }
    let shape = field("shape")?;
    let inner = shape
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or("the .npy header's shape is not a tuple")?;
    let shape = inner
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| {
            d.parse::<usize>()
                .map_err(|_| format!("the shape's dimension `{d}` is not a size"))
        })
        .collect::<Result<Vec<usize>, String>>()?;
    let count = shape
        .iter()
        .try_fold(1usize, |product, &d| product.checked_mul(d))
        .ok_or("the array's shape overflows")?;
    let data = &bytes[start + length..];
    if Some(data.len()) != count.checked_mul(width) {
        return Err(format!(
            "the array holds {} bytes of data where its shape {shape:?} needs {}",
            data.len(),
            count.saturating_mul(width)
        ));
    }
    let values = match width {
        4 => data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        _ => data
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32)
            .collect(),
    };
    Ok(Array { shape, values })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An .npy file as NumPy 1.x writes it (version 1, header padded to 64 bytes).
    fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
        let mut header =
            format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(data);
        bytes
    }

    #[test]
    fn float_arrays_read_with_their_shape_and_bad_ones_are_refused() {
        let values = [0.5f32, -1.25, 3.0, 7.0, 0.0, -2.5];
        let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let array = read(&npy("<f4", "(2, 3)", &data)).unwrap();
        assert_eq!(array.shape, [2, 3]);
        assert_eq!(array.values, values);
        let wide: Vec<u8> = values
            .iter()
            .flat_map(|&v| f64::from(v).to_le_bytes())
            .collect();
        let array = read(&npy("<f8", "(6,)", &wide)).unwrap();
        assert_eq!((array.shape, array.values), (vec![6], values.to_vec()));
        for (bytes, says) in [
            (npy("<i8", "(6,)", &wide), "<i8"),
            (npy("<f4", "(2, 4)", &data), "needs 32"),
            (npy("<f4", "(2, x)", &data), "`x`"),
            (b"PK\x03\x04 a zip".to_vec(), "magic"),
            (npy("<f4", "(2, 3)", &data).replace_fortran(), "Fortran"),
        ] {
            let error = read(&bytes).unwrap_err();
            assert!(error.contains(says), "{error}");
        }
    }

    trait Fortran {
        fn replace_fortran(self) -> Vec<u8>;
    }
    impl Fortran for Vec<u8> {
        /// The same file with `'fortran_order': True` (padded to the same length).
        fn replace_fortran(mut self) -> Vec<u8> {
            let at = self.windows(5).position(|w| w == b"False").unwrap();
            self[at..at + 5].copy_from_slice(b"True ");
            self
        }
    }
}
