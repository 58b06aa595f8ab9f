//! Measuring the reader: readings scored against a truth ([`compare`]), the
//! accuracy-against-noise sweep of the paper's Fig. 7 ([`evaluate`]), the
//! HTML report ([`report`]) and the charts both draw ([`plot`]).

pub mod compare;
pub mod evaluate;
pub mod motion_map;
pub mod plot;
pub mod report;
