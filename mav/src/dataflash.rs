//! The framing of ArduPilot's DataFlash logs (`.bin`), shared by the SITL's writer and
//! holdfast's reader: every record is [`HEAD`] and a type byte, then packed little-endian
//! fields whose layout an FMT record ([`FMT_TYPE`], [`FMT_LEN`] bytes; `log_Format` in
//! `libraries/AP_Logger/LogStructure.h`) gives first.

/// The two bytes starting every record (`HEAD_BYTE1`, `HEAD_BYTE2` of AP_Logger).
pub const HEAD: [u8; 2] = [0xA3, 0x95];
/// The message type of FMT records (`LOG_FORMAT_MSG`).
pub const FMT_TYPE: u8 = 128;
/// Bytes of an FMT record, header included (`sizeof(log_Format)`).
pub const FMT_LEN: usize = 89;

/// Bytes of one field of format character `c` (AP_Logger/LogStructure.h's table); `None` for a
/// character ArduPilot does not define.
pub fn field_size(c: u8) -> Option<usize> {
    Some(match c {
        b'b' | b'B' | b'M' => 1,
        b'h' | b'H' | b'c' | b'C' => 2,
        b'i' | b'I' | b'f' | b'e' | b'E' | b'L' | b'n' => 4,
        b'd' | b'q' | b'Q' => 8,
        b'N' => 16,
        b'Z' | b'a' => 64,
        _ => return None,
    })
}
