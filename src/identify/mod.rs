//! `holdfast identify`: the vessel model of eq (7-8) fitted from a log of the boat being driven
//! (issue 12). Every log format is read into one [`log::DriveLog`]; the fit works on that.

pub mod dataflash;
pub mod log;
