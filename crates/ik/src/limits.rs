//! Sizes a URDF controls, checked before it is parsed (mirrored in `python/manualbot/limits.py`).

use crate::error::{Error, Result};

/// Largest URDF text, bytes.
pub const MAX_URDF_BYTES: usize = 16 << 20;
/// Deepest element nesting of a URDF (real files nest 4 or 5 deep; the XML parser recurses per
/// level, and 15 000 levels overflowed its stack).
pub const MAX_URDF_DEPTH: usize = 64;

/// Fails when `text` is larger than [`MAX_URDF_BYTES`] or nests elements deeper than
/// [`MAX_URDF_DEPTH`]. A light scan (comments, CDATA, processing instructions, declarations and
/// quoted attribute values skipped); malformed markup is left for the parser to report.
pub fn check_urdf_text(text: &str) -> Result<()> {
    if text.len() > MAX_URDF_BYTES {
        return Err(Error::UrdfFormat(format!("the URDF is {} bytes, over the limit of {MAX_URDF_BYTES}", text.len())));
    }
    let b = text.as_bytes();
    let find = |from: usize, pat: &[u8]| b[from.min(b.len())..].windows(pat.len()).position(|w| w == pat).map(|i| from + i + pat.len());
    let (mut i, mut depth, mut line) = (0usize, 0usize, 1usize);
    while i < b.len() {
        if b[i] == b'\n' {
            line += 1;
        }
        if b[i] != b'<' {
            i += 1;
            continue;
        }
        let rest = &b[i..];
        let end = if rest.starts_with(b"<!--") {
            find(i + 4, b"-->")
        } else if rest.starts_with(b"<![CDATA[") {
            find(i + 9, b"]]>")
        } else if rest.starts_with(b"<?") {
            find(i + 2, b"?>")
        } else if rest.starts_with(b"<!") {
            // a declaration, possibly with an internal subset [ ... ]
            let mut j = i + 2;
            let mut brackets = 0usize;
            loop {
                match b.get(j) {
                    None => break None,
                    Some(b'[') => brackets += 1,
                    Some(b']') => brackets = brackets.saturating_sub(1),
                    Some(b'>') if brackets == 0 => break Some(j + 1),
                    _ => {}
                }
                j += 1;
            }
        } else {
            // a start or end tag: to its '>' outside quoted attribute values
            let mut j = i + 1;
            let mut quote = None;
            let close = loop {
                match (b.get(j), quote) {
                    (None, _) => break None,
                    (Some(&c), Some(q)) if c == q => quote = None,
                    (Some(&c), None) if c == b'"' || c == b'\'' => quote = Some(c),
                    (Some(b'>'), None) => break Some(j),
                    _ => {}
                }
                j += 1;
            };
            if let Some(close) = close {
                if rest.get(1) == Some(&b'/') {
                    depth = depth.saturating_sub(1);
                } else if b[close - 1] != b'/' {
                    depth += 1;
                    if depth > MAX_URDF_DEPTH {
                        return Err(Error::UrdfFormat(format!(
                            "elements nest deeper than {MAX_URDF_DEPTH} levels (line {line})"
                        )));
                    }
                }
            }
            close.map(|c| c + 1)
        };
        match end {
            Some(e) => {
                line += b[i + 1..e.min(b.len())].iter().filter(|&&c| c == b'\n').count();
                i = e;
            }
            None => return Ok(()), // unterminated: the parser reports it
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deep_nesting_is_refused_before_parsing() {
        let deep = format!("<robot name=\"r\">{}{}<link name=\"base_link\"/></robot>", "<a>".repeat(15000), "</a>".repeat(15000));
        assert!(matches!(check_urdf_text(&deep), Err(Error::UrdfFormat(m)) if m.contains("deeper")));
        assert!(matches!(crate::urdf::chain_from_urdf_str(&deep, "base_link", "x"), Err(Error::UrdfFormat(_))));
        // self-closing tags, comments, quoted '>' and declarations do not count as levels
        let flat = format!(
            "<?xml version=\"1.0\"?><!DOCTYPE r [<!ENTITY e \"x\">]><robot name=\"a>b\"><!-- <a><a> -->{}<x/></robot>",
            "<link name=\"l\"/>".repeat(1000)
        );
        assert!(check_urdf_text(&flat).is_ok());
        let ok = format!("<robot>{}{}</robot>", "<a>".repeat(MAX_URDF_DEPTH - 1), "</a>".repeat(MAX_URDF_DEPTH - 1));
        assert!(check_urdf_text(&ok).is_ok());
    }
}
