//! A minimal ZIP writer (stored entries, no compression) for FMU archives:
//! FMI requires a ZIP file, and a stored archive is what every importer
//! reads. The CRC-32 is the ZIP one (IEEE 802.3 polynomial, reflected).

use crate::error::{FmuError, Result};

fn crc32(data: &[u8]) -> u32 {
    let mut table = [0u32; 256];
    for (i, t) in table.iter_mut().enumerate() {
        let mut c = i as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
        *t = c;
    }
    let mut c = !0u32;
    for &b in data {
        c = table[((c ^ u32::from(b)) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

/// A ZIP archive of `entries` (`/`-separated names, contents), stored.
pub fn zip_stored(entries: &[(String, Vec<u8>)]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    let too_big = || FmuError::Resource("an FMU archive over 4 GiB cannot be written".into());
    for (name, data) in entries {
        let offset = u32::try_from(out.len()).map_err(|_| too_big())?;
        let size = u32::try_from(data.len()).map_err(|_| too_big())?;
        let nlen = u16::try_from(name.len()).map_err(|_| too_big())?;
        let crc = crc32(data);
        // Version 2.0, no flags, stored, DOS time 1980-01-01 00:00.
        let common = |v: &mut Vec<u8>| {
            put16(v, &[20, 0, 0, 0, 0x21]);
            put32(v, &[crc, size, size]);
            put16(v, &[nlen, 0]);
        };
        put32(&mut out, &[0x0403_4b50]);
        common(&mut out);
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(data);
        put32(&mut central, &[0x0201_4b50]);
        put16(&mut central, &[0x031e]); // made by: Unix, 3.0
        common(&mut central);
        put16(&mut central, &[0, 0, 0]); // comment length, disk, internal attributes
        put32(&mut central, &[0o100755 << 16, offset]); // rwxr-xr-x
        central.extend_from_slice(name.as_bytes());
    }
    let cd_offset = u32::try_from(out.len()).map_err(|_| too_big())?;
    let cd_size = u32::try_from(central.len()).map_err(|_| too_big())?;
    let n = u16::try_from(entries.len()).map_err(|_| too_big())?;
    out.extend_from_slice(&central);
    put32(&mut out, &[0x0605_4b50]);
    put16(&mut out, &[0, 0, n, n]);
    put32(&mut out, &[cd_size, cd_offset]);
    put16(&mut out, &[0]);
    Ok(out)
}

/// Appends little-endian u16 fields (ZIP header fields are all u16 or u32).
fn put16(v: &mut Vec<u8>, fields: &[u16]) {
    fields
        .iter()
        .for_each(|f| v.extend_from_slice(&f.to_le_bytes()));
}

/// Appends little-endian u32 fields.
fn put32(v: &mut Vec<u8>, fields: &[u32]) {
    fields
        .iter()
        .for_each(|f| v.extend_from_slice(&f.to_le_bytes()));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_the_check_value() {
        // The CRC-32 check value of "123456789".
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn archive_has_its_entries_and_an_end_record() {
        let z = zip_stored(&[("a/b.txt".into(), b"hello".to_vec())]).unwrap();
        assert_eq!(&z[..4], b"PK\x03\x04");
        assert_eq!(&z[z.len() - 22..z.len() - 18], b"PK\x05\x06");
        assert!(z.windows(7).any(|w| w == b"a/b.txt"));
    }
}
