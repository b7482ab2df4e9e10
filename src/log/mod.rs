//! Recordings of runs: CSV time series and (feature-independent) MCAP files for Foxglove.

pub mod csv;
