//! The time series of one run as CSV: columns `t`, then per joint i (from 1)
//! `q1_i, dq1_i, q2_i, dq2_i, u_i, q1d_i`; one row per control period.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::record::{RecordError, Recorder, Sample};
use crate::engine::EngineKind;

/// Writes the samples of one engine to a CSV file as they arrive.
#[derive(Debug)]
pub struct CsvRecorder {
    path: PathBuf,
    engine: EngineKind,
    writer: BufWriter<File>,
    header_written: bool,
}

impl CsvRecorder {
    /// Creates (truncates) the file for the samples of `engine`, under its partial name
    /// until [`CsvRecorder::finish`] (see [`crate::output`]); fails with the path named
    /// if it cannot be written.
    pub fn create(path: &Path, engine: EngineKind) -> Result<CsvRecorder, RecordError> {
        let file =
            File::create(crate::output::partial(path)).map_err(|cause| RecordError::Write {
                path: path.into(),
                cause,
            })?;
        Ok(CsvRecorder {
            path: path.into(),
            engine,
            writer: BufWriter::new(file),
            header_written: false,
        })
    }

    /// Flushes everything written and gives the complete file its name. A recorder
    /// dropped without it leaves the partial file, readable up to where it stopped.
    pub fn finish(mut self) -> Result<(), RecordError> {
        let error = |cause| RecordError::Write {
            path: crate::output::partial(&self.path),
            cause,
        };
        self.writer.flush().map_err(error)?;
        crate::output::commit(&self.path).map_err(error)
    }

    fn write_row<const N: usize>(&mut self, s: &Sample<N>) -> std::io::Result<()> {
        if !self.header_written {
            write!(self.writer, "t")?;
            for i in 1..=N {
                write!(self.writer, ",q1_{i},dq1_{i},q2_{i},dq2_{i},u_{i},q1d_{i}")?;
            }
            writeln!(self.writer)?;
            self.header_written = true;
        }
        write!(self.writer, "{}", s.t)?;
        let x = s.state;
        for i in 0..N {
            let values = [
                x.q1[i],
                x.dq1[i],
                x.q2[i],
                x.dq2[i],
                s.output.u[i],
                s.reference.position()[i],
            ];
            for v in values {
                write!(self.writer, ",{v}")?;
            }
        }
        writeln!(self.writer)
    }
}

impl<const N: usize> Recorder<N> for CsvRecorder {
    fn record(&mut self, sample: &Sample<N>) -> Result<(), RecordError> {
        if sample.engine != self.engine {
            return Ok(());
        }
        self.write_row(sample).map_err(|cause| RecordError::Write {
            path: crate::output::partial(&self.path),
            cause,
        })
    }
}
