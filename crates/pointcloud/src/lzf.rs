//! LZF (liblzf) compression as used by PCD `binary_compressed`.

/// Decompresses `input` into exactly `expected` bytes.
///
/// On malformed data returns the byte offset (within `input`) where decoding failed and why.
pub fn decompress(input: &[u8], expected: usize) -> Result<Vec<u8>, (usize, String)> {
    let mut out: Vec<u8> = Vec::new();
    out.try_reserve_exact(expected).map_err(|_| (0, format!("cannot allocate the declared {expected} bytes")))?;
    let mut i = 0usize;
    while i < input.len() {
        let ctrl = input[i] as usize;
        let at = i;
        i += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            if i + len > input.len() {
                return Err((at, format!("literal run of {len} bytes passes the end of the data")));
            }
            if out.len() + len > expected {
                return Err((at, format!("output would exceed the declared {expected} bytes")));
            }
            out.extend_from_slice(&input[i..i + len]);
            i += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                let Some(&b) = input.get(i) else {
                    return Err((at, "back-reference length byte missing".into()));
                };
                len += b as usize;
                i += 1;
            }
            len += 2;
            let Some(&b) = input.get(i) else {
                return Err((at, "back-reference offset byte missing".into()));
            };
            i += 1;
            let back = ((ctrl & 0x1f) << 8) + b as usize + 1;
            if back > out.len() {
                return Err((at, format!("back-reference {back} bytes before the start of the output")));
            }
            if out.len() + len > expected {
                return Err((at, format!("output would exceed the declared {expected} bytes")));
            }
            let start = out.len() - back;
            if back >= len {
                out.extend_from_within(start..start + len);
            } else {
                for k in 0..len {
                    let v = out[start + k];
                    out.push(v);
                }
            }
        }
    }
    if out.len() != expected {
        return Err((input.len(), format!("decompressed to {} bytes, header declares {expected}", out.len())));
    }
    Ok(out)
}

/// Compresses `input` with a greedy hash-chain-free LZF encoder (liblzf-compatible output).
#[must_use]
pub fn compress(input: &[u8]) -> Vec<u8> {
    const HLOG: usize = 14;
    const MAX_OFF: usize = 1 << 13;
    const MAX_REF: usize = (1 << 8) + (1 << 3);
    let n = input.len();
    let mut out = Vec::with_capacity(n + n / 16 + 64);
    let mut table = vec![0usize; 1 << HLOG]; // stores position + 1
    let mut lit_start = 0usize;
    let mut i = 0usize;
    let flush = |out: &mut Vec<u8>, from: usize, to: usize| {
        let mut s = from;
        while s < to {
            let len = (to - s).min(32);
            out.push((len - 1) as u8);
            out.extend_from_slice(&input[s..s + len]);
            s += len;
        }
    };
    while i + 2 < n {
        let h = ((u32::from(input[i]) << 16 | u32::from(input[i + 1]) << 8 | u32::from(input[i + 2]))
            .wrapping_mul(2_654_435_761)
            >> (32 - HLOG)) as usize;
        let cand = table[h];
        table[h] = i + 1;
        if cand > 0 {
            let r = cand - 1;
            let off = i - r - 1;
            if off < MAX_OFF && input[r] == input[i] && input[r + 1] == input[i + 1] && input[r + 2] == input[i + 2] {
                let maxlen = (n - i).min(MAX_REF);
                let mut len = 3;
                while len < maxlen && input[r + len] == input[i + len] {
                    len += 1;
                }
                flush(&mut out, lit_start, i);
                let l = len - 2;
                if l < 7 {
                    out.push(((l << 5) | (off >> 8)) as u8);
                } else {
                    out.push(((7 << 5) | (off >> 8)) as u8);
                    out.push((l - 7) as u8);
                }
                out.push((off & 0xff) as u8);
                i += len;
                lit_start = i;
                continue;
            }
        }
        i += 1;
    }
    flush(&mut out, lit_start, n);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip() {
        let mut data = Vec::new();
        for k in 0..20000u32 {
            data.extend_from_slice(&((k / 7) as f32).to_le_bytes());
        }
        data.extend_from_slice(b"abcabcabcabcabcabcabcabcabcabc xyz");
        let c = compress(&data);
        assert!(c.len() < data.len());
        assert_eq!(decompress(&c, data.len()).unwrap(), data);
        assert!(decompress(&c, data.len() + 1).is_err());
        assert!(decompress(&[0xff, 0x00], 10).is_err());
        assert_eq!(decompress(&compress(b""), 0).unwrap(), b"");
        assert_eq!(decompress(&compress(b"ab"), 2).unwrap(), b"ab");
    }
}
