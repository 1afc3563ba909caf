//! `holdfast identify`: the vessel model of eq (7-8) fitted from a log of the boat being driven
//! (issue 12). Every log format is read into one [`log::DriveLog`]; the fit works on that.

pub mod log;
pub mod run;

// Until the `ident` helper's fit lands: the same call shape (see standin.rs).
mod standin;
pub use standin::{identify, FitReport, Identified, IdentifyError, IdentifyOptions};
