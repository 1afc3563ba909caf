//! ArduPilot DataFlash `.bin` reader: the `dflash` helper's; a stub until it lands.

use super::log::{DriveLog, LogError};

/// Read a DataFlash log.
pub fn read(bytes: &[u8]) -> Result<DriveLog, LogError> {
    let _ = bytes;
    Err(LogError::UnknownFormat)
}
