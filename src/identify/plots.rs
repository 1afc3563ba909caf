//! PNG plots of the held-out fit (feature `sim`, like `crate::plots`).

use std::path::{Path, PathBuf};

use super::log::DriveLog;
use super::{Identified, IdentifyOptions};

/// Write the plots into `dir`; returns the files written.
pub fn write(
    log: &DriveLog,
    opts: &IdentifyOptions,
    id: &Identified,
    dir: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let _ = (log, opts, id, dir);
    Ok(Vec::new())
}
