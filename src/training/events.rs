//! TensorBoard scalars beside a CSV training log: `events.out.tfevents.aod`, the log's rows as
//! TensorBoard event records, so `tensorboard --logdir runs/<exp>` shows every stage's curves
//! (each stage folder a run, each column a tag).
//!
//! The file is TensorBoard's: TFRecord framing (a little-endian u64 length, its masked CRC-32C,
//! the bytes, their masked CRC-32C) around `tensorflow.Event` protobuf messages, the first a
//! `file_version` of `brain.Event:2`, then one per row with a `Summary` of `simple_value`s.
//! No maintained crate writes it without a protobuf compiler at build time (`tboard` runs
//! `prost-build`, which needs `protoc`, and names its files by host and clock), so the three
//! messages are declared here with `prost`'s derive and the checksum is the `crc32c` crate's.
//! The file is a function of the CSV's rows: `wall_time` is a fixed epoch plus the row's
//! `seconds` cell, and a resumed log rewrites it from the rows it kept.

use anyhow::{Context, Result};
use prost::Message as _;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The event file's name: TensorBoard reads every file whose name holds `tfevents`.
pub const EVENTS_FILE: &str = "events.out.tfevents.aod";
/// `wall_time` of the first record: 2024-01-01T00:00:00Z, as the recordings' epoch.
const EPOCH_S: f64 = 1_704_067_200.0;

/// `tensorflow.Event` (the fields written here).
#[derive(Clone, PartialEq, prost::Message)]
struct Event {
    #[prost(double, tag = "1")]
    wall_time: f64,
    #[prost(int64, tag = "2")]
    step: i64,
    #[prost(oneof = "What", tags = "3, 5")]
    what: Option<What>,
}

/// `tensorflow.Event.what`.
#[derive(Clone, PartialEq, prost::Oneof)]
enum What {
    #[prost(string, tag = "3")]
    FileVersion(String),
    #[prost(message, tag = "5")]
    Summary(Summary),
}

/// `tensorflow.Summary`.
#[derive(Clone, PartialEq, prost::Message)]
struct Summary {
    #[prost(message, repeated, tag = "1")]
    value: Vec<SummaryValue>,
}

/// `tensorflow.Summary.Value` with its `simple_value` (field 2 of its `value` oneof).
#[derive(Clone, PartialEq, prost::Message)]
struct SummaryValue {
    #[prost(string, tag = "1")]
    tag: String,
    #[prost(float, tag = "2")]
    simple_value: f32,
}

/// TFRecord's masked CRC-32C.
fn masked_crc(bytes: &[u8]) -> u32 {
    let c = crc32c::crc32c(bytes);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One TFRecord holding `event`.
fn record(event: &Event) -> Vec<u8> {
    let data = event.encode_to_vec();
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(&data);
    out.extend_from_slice(&masked_crc(&data).to_le_bytes());
    out
}

/// The event file of a CSV log with `header`: which column is the step, which is the time.
pub struct EventFile {
    file: std::fs::File,
    path: PathBuf,
    header: Vec<String>,
    step: usize,
    seconds: Option<usize>,
}

impl EventFile {
    /// Starts `path` afresh (replacing an older one) for a log with `header`, whose
    /// `step_column` gives each row's step: the version record, then `rows` (cells as in the
    /// CSV, an empty one not measured).
    pub fn create(path: &Path, header: &[&str], step_column: &str, rows: &[Vec<String>]) -> Result<Self> {
        let step = header.iter().position(|&h| h == step_column).expect("the step column is in the header");
        let file = std::fs::File::create(path).with_context(|| format!("writing {}", path.display()))?;
        let mut events = Self {
            file,
            path: path.to_path_buf(),
            header: header.iter().map(|h| h.to_string()).collect(),
            step,
            seconds: header.iter().position(|&h| h == "seconds"),
        };
        let version = Event { wall_time: EPOCH_S, step: 0, what: Some(What::FileVersion("brain.Event:2".into())) };
        let mut bytes = record(&version);
        for row in rows {
            bytes.extend(events.row_record(row));
        }
        events.write(&bytes)?;
        Ok(events)
    }

    /// The record of one CSV row: every filled numeric cell but the step and the time, as a
    /// scalar tagged with its column; nothing for a row without one.
    fn row_record<S: AsRef<str>>(&self, cells: &[S]) -> Vec<u8> {
        let number = |i: usize| cells.get(i).and_then(|c| c.as_ref().trim().parse::<f64>().ok());
        let Some(step) = number(self.step) else { return Vec::new() };
        let value: Vec<SummaryValue> = self
            .header
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != self.step && Some(i) != self.seconds)
            .filter_map(|(i, tag)| number(i).map(|v| SummaryValue { tag: tag.clone(), simple_value: v as f32 }))
            .collect();
        if value.is_empty() {
            return Vec::new();
        }
        let wall_time = EPOCH_S + self.seconds.and_then(number).unwrap_or(0.0);
        record(&Event { wall_time, step: step as i64, what: Some(What::Summary(Summary { value })) })
    }

    /// Appends the record of one CSV row and flushes it.
    pub fn row<S: AsRef<str>>(&mut self, cells: &[S]) -> Result<()> {
        let bytes = self.row_record(cells);
        if bytes.is_empty() { Ok(()) } else { self.write(&bytes) }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.file
            .write_all(bytes)
            .and_then(|()| self.file.flush())
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

/// Reads back an event file's scalars as `(step, tag, value)`, checking every length and
/// checksum (for tests and for tools that would rather not depend on TensorBoard).
pub fn read_scalars(path: &Path) -> Result<Vec<(i64, String, f32)>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut at = 0;
    let mut out = Vec::new();
    let bad = |what: &str, at: usize| anyhow::anyhow!("{}: {what} at byte {at}", path.display());
    while at < bytes.len() {
        let head = bytes.get(at..at + 12).ok_or_else(|| bad("a record cut short", at))?;
        let len = u64::from_le_bytes(head[..8].try_into().expect("8 bytes")) as usize;
        if masked_crc(&head[..8]).to_le_bytes() != head[8..12] {
            return Err(bad("a bad length checksum", at));
        }
        let data = bytes.get(at + 12..at + 12 + len).ok_or_else(|| bad("a record cut short", at))?;
        let crc = bytes.get(at + 12 + len..at + 16 + len).ok_or_else(|| bad("a record cut short", at))?;
        if masked_crc(data).to_le_bytes() != crc {
            return Err(bad("a bad data checksum", at));
        }
        let event = Event::decode(data).map_err(|e| bad(&format!("an undecodable event ({e})"), at))?;
        if let Some(What::Summary(s)) = event.what {
            out.extend(s.value.into_iter().map(|v| (event.step, v.tag, v.simple_value)));
        }
        at += 16 + len;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_masked_crc_is_tensorflows() {
        // CRC-32C's check values (RFC 3720), and the masked values of Python tensorboard's
        // `masked_crc32c`, computed once.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(crc32c::crc32c(&[0u8; 32]), 0x8a91_36aa);
        assert_eq!(masked_crc(b"foo"), 0xfebe_8a61);
        assert_eq!(masked_crc(b"123456789"), 0xc78a_b0e5);
    }

    #[test]
    fn rows_become_scalars_by_step_and_a_damaged_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(EVENTS_FILE);
        let header = ["update", "loss", "validation_map", "seconds"];
        let rows = vec![vec!["10".to_string(), "0.5".into(), "".into(), "1.5".into()]];
        let mut ev = EventFile::create(&path, &header, "update", &rows).unwrap();
        ev.row(&["20", "0.25", "0.75", "3"]).unwrap();
        ev.row(&["30", "", "", "4"]).unwrap(); // nothing measured: no record
        let got = read_scalars(&path).unwrap();
        assert_eq!(got, vec![(10, "loss".into(), 0.5), (20, "loss".into(), 0.25), (20, "validation_map".into(), 0.75)]);
        let mut bytes = std::fs::read(&path).unwrap();
        let n = bytes.len();
        bytes[n - 6] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let err = read_scalars(&path).unwrap_err().to_string();
        assert!(err.contains("bad data checksum"), "{err}");
    }
}
