//! Zero-padded fixed-size text fields (stage names, messages).

use super::STAGE_NAME_LEN;

/// Writes `name` into a zero-padded fixed-size field, truncated at a UTF-8 boundary.
pub fn write_name(dst: &mut [u8; STAGE_NAME_LEN], name: &str) {
    write_text(dst, name);
}

/// Reads a zero-padded name written by [`write_name`] (up to the first invalid UTF-8 byte).
pub fn read_name(src: &[u8; STAGE_NAME_LEN]) -> &str {
    read_text(src)
}

/// Writes `text` into a zero-padded fixed-size field, truncated at a UTF-8 boundary.
pub fn write_text<const N: usize>(dst: &mut [u8; N], text: &str) {
    *dst = [0; N];
    let mut end = text.len().min(N);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    dst[..end].copy_from_slice(&text.as_bytes()[..end]);
}

/// Reads a zero-padded text written by [`write_text`] (up to the first invalid UTF-8 byte).
pub fn read_text<const N: usize>(src: &[u8; N]) -> &str {
    let end = src.iter().position(|&b| b == 0).unwrap_or(N);
    match core::str::from_utf8(&src[..end]) {
        Ok(s) => s,
        Err(e) => core::str::from_utf8(&src[..e.valid_up_to()]).unwrap_or(""),
    }
}
