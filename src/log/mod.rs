//! Recordings of runs: CSV time series, and MCAP files that replay in Foxglove (plots of
//! every signal, the engine differences, and both arms in 3D) with a layout made for each.

pub mod csv;
pub mod layout;
pub mod mcap;
pub mod scene;
pub mod table;
