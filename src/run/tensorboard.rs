//! TensorBoard event files (`[train] tensorboard = true`): watch a long run as it trains with
//! `tensorboard --logdir runs`.
//!
//! ```text
//! runs/<name>/events.out.tfevents.eamarl   train/<column> for every metrics.csv column,
//!                                           eval/<column> for every eval.csv column
//! ```
//!
//! Each CSV row is one event whose step is the row's `episode` and whose scalars are the row's
//! other fields exactly as the CSV writes them (parsed as f32; an empty field, a loss before the
//! first update, is no point), so a curve in TensorBoard is the CSV's column. Every start of a
//! run, fresh or resumed, rebuilds the file from the CSVs (a resume has cut them back to its
//! checkpoint) and then appends as rows are written: a resumed run's events are the
//! uninterrupted run's, with no point missing or twice, and turning `tensorboard` on at a
//! resume gives the whole curve. Training and evaluation rows are merged by episode, as the
//! loop writes them, because TensorBoard drops every point at or after a step that goes back.
//! An event's wall time is the run's start (the file's first event, kept across rebuilds)
//! plus the row's `wall_s`, so TensorBoard's "relative" axis is the CSVs' wall seconds.
//!
//! The file is TFRecord framing (length, masked CRC-32C of the length, an `Event` protobuf,
//! masked CRC-32C of it) around the three messages of TensorFlow's `event.proto` /
//! `summary.proto` we write, declared here with prost's derive (no protoc, no generated code).

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use prost::Message;

use crate::Error;

/// The event file's name in a run folder (TensorBoard reads files whose name holds `tfevents`).
pub const EVENTS: &str = "events.out.tfevents.eamarl";
/// The temporary name a rebuilt event file is written under (no `tfevents`: never read).
pub const EVENTS_TMP: &str = ".events.tmp";
/// The first event of every file (TensorBoard's own writers' version).
const FILE_VERSION: &str = "brain.Event:2";

/// `tensorflow.Event` (event.proto): the fields we write.
#[derive(Clone, PartialEq, Message)]
pub struct Event {
    #[prost(double, tag = "1")]
    pub wall_time: f64,
    #[prost(int64, tag = "2")]
    pub step: i64,
    /// Set on the first event only (one of `what`).
    #[prost(string, optional, tag = "3")]
    pub file_version: Option<String>,
    /// Set on every other event (one of `what`).
    #[prost(message, optional, tag = "5")]
    pub summary: Option<Summary>,
}

/// `tensorflow.Summary` (summary.proto).
#[derive(Clone, PartialEq, Message)]
pub struct Summary {
    #[prost(message, repeated, tag = "1")]
    pub value: Vec<SummaryValue>,
}

/// `tensorflow.Summary.Value`: a tag and its scalar (`simple_value`, one of `value`).
#[derive(Clone, PartialEq, Message)]
pub struct SummaryValue {
    #[prost(string, tag = "1")]
    pub tag: String,
    #[prost(float, optional, tag = "2")]
    pub simple_value: Option<f32>,
}

/// TFRecord's checksum: CRC-32C, rotated and offset.
fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c::crc32c(data);
    (c.rotate_right(15)).wrapping_add(0xa282_ead8)
}

/// One TFRecord: length, its checksum, the data, its checksum.
fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
    out
}

/// The events of a file, in order, checking every checksum. A truncated last record (a crash
/// while it was written) ends the list; a checksum that fails is an error naming the file.
pub fn read(path: &Path) -> Result<Vec<Event>, Error> {
    let bytes = fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |at: usize, what: &str| {
        Error::Usage(format!(
            "{}: not a TensorBoard event file ({what} at byte {at})",
            path.display()
        ))
    };
    let mut events = Vec::new();
    let mut at = 0;
    while at + 12 <= bytes.len() {
        let len_bytes = &bytes[at..at + 8];
        let crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().expect("4 bytes"));
        if crc != masked_crc(len_bytes) {
            return Err(bad(at, "length checksum"));
        }
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes")) as usize;
        let start = at + 12;
        let Some(end) = start.checked_add(len).filter(|e| e + 4 <= bytes.len()) else {
            break;
        };
        let data = &bytes[start..end];
        let crc = u32::from_le_bytes(bytes[end..end + 4].try_into().expect("4 bytes"));
        if crc != masked_crc(data) {
            return Err(bad(at, "data checksum"));
        }
        events.push(Event::decode(data).map_err(|_| bad(at, "an undecodable event"))?);
        at = end + 4;
    }
    Ok(events)
}

/// A CSV of eamarl's (metrics.csv, eval.csv) as its column names and its rows' fields.
struct Csv {
    columns: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(path: &Path) -> Result<Self, Error> {
        let text = fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut lines = text.lines();
        let columns = lines
            .next()
            .unwrap_or_default()
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect();
        Ok(Self { columns, rows })
    }
}

/// Seconds since the Unix epoch now.
fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// A run's event file, rebuilt from its CSVs when the run starts and appended to as rows are
/// written.
pub struct EventWriter {
    path: PathBuf,
    file: File,
    /// Wall time of the run's start: an event's wall time is this plus its row's `wall_s`.
    start: f64,
}

impl EventWriter {
    /// The event file of the run in `dir`, rebuilt from `metrics` and (when the run evaluates)
    /// `eval`, as they are now. `wall_s` is the run's wall seconds so far (0 for a new run): the
    /// start time is kept from the file there (its first event) or else taken as now − `wall_s`.
    pub fn open(
        dir: &Path,
        metrics: &Path,
        eval: Option<&Path>,
        wall_s: f64,
    ) -> Result<Self, Error> {
        let path = dir.join(EVENTS);
        let start = read(&path)
            .ok()
            .and_then(|e| {
                e.first()
                    .filter(|e| e.file_version.is_some())
                    .map(|e| e.wall_time)
            })
            .unwrap_or_else(|| now() - wall_s);
        let train = Csv::read(metrics)?;
        let eval = eval.map(Csv::read).transpose()?;
        let episode = |r: &Vec<String>| r.first().and_then(|e| e.parse::<u64>().ok());
        let mut bytes = record(
            &Event {
                wall_time: start,
                step: 0,
                file_version: Some(FILE_VERSION.into()),
                summary: None,
            }
            .encode_to_vec(),
        );
        // merged by episode, training before evaluation at the same one (as the loop writes)
        let (mut i, mut j) = (0, 0);
        let no_rows = Vec::new();
        let eval_rows = eval.as_ref().map_or(&no_rows, |c| &c.rows);
        while i < train.rows.len() || j < eval_rows.len() {
            let take_train = j >= eval_rows.len()
                || (i < train.rows.len() && episode(&train.rows[i]) <= episode(&eval_rows[j]));
            let (prefix, columns, row) = if take_train {
                i += 1;
                ("train", &train.columns, &train.rows[i - 1])
            } else {
                j += 1;
                let columns = &eval.as_ref().expect("eval rows have a header").columns;
                ("eval", columns, &eval_rows[j - 1])
            };
            if let Some(e) = row_event(start, prefix, columns, row) {
                bytes.extend(record(&e.encode_to_vec()));
            }
        }
        let tmp = dir.join(EVENTS_TMP);
        fs::write(&tmp, &bytes)
            .and_then(|_| fs::rename(&tmp, &path))
            .map_err(|e| Error::io(&path, e))?;
        let file = OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        Ok(Self { path, file, start })
    }

    /// Append the row `line` (as a CSV writes it, header `header`) under `prefix`
    /// (`train`, `eval`).
    pub fn add(&mut self, prefix: &str, header: &str, line: &str) -> Result<(), Error> {
        let columns: Vec<String> = header.trim_end().split(',').map(str::to_string).collect();
        let row: Vec<String> = line.trim_end().split(',').map(str::to_string).collect();
        let Some(e) = row_event(self.start, prefix, &columns, &row) else {
            return Ok(());
        };
        self.file
            .write_all(&record(&e.encode_to_vec()))
            .map_err(|e| Error::io(&self.path, e))
    }
}

/// The event of one CSV row: step = its `episode`, wall time = `start` + its `wall_s`, one
/// scalar per other non-empty field. None for a row without an episode number.
fn row_event(start: f64, prefix: &str, columns: &[String], row: &[String]) -> Option<Event> {
    let step = row.first()?.parse::<i64>().ok()?;
    let mut wall = 0.0;
    let mut value = Vec::new();
    for (c, v) in columns.iter().zip(row).skip(1) {
        let Ok(x) = v.parse::<f64>() else { continue };
        if c == "wall_s" {
            wall = x;
        }
        value.push(SummaryValue {
            tag: format!("{prefix}/{c}"),
            simple_value: Some(x as f32),
        });
    }
    Some(Event {
        wall_time: start + wall,
        step,
        file_version: None,
        summary: Some(Summary { value }),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_is_castagnoli() {
        // the standard check value of CRC-32C (TFRecord's checksum), not CRC-32's 0xCBF43926;
        // TensorBoard's own reader checking every record is the Python suite's test
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn rows_round_trip_through_a_file() {
        let dir = std::env::temp_dir().join(format!("eamarl-tb-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let m = dir.join("metrics.csv");
        let e = dir.join("eval.csv");
        fs::write(
            &m,
            "episode,step,wall_s,reward,loss\n10,250,1.5,-3.25,\n20,500,3.0,-2.5,0.125\n",
        )
        .unwrap();
        fs::write(
            &e,
            "episode,step,wall_s,reward,reward_std\n10,250,1.6,-3.0,0.5\n",
        )
        .unwrap();
        let mut w = EventWriter::open(&dir, &m, Some(&e), 0.0).unwrap();
        w.add(
            "eval",
            "episode,step,wall_s,reward,reward_std\n",
            "20,500,3.1,-2.0,0.25\n",
        )
        .unwrap();
        let ev = read(&dir.join(EVENTS)).unwrap();
        assert_eq!(ev[0].file_version.as_deref(), Some(FILE_VERSION));
        let steps: Vec<(i64, Vec<(String, f32)>)> = ev[1..]
            .iter()
            .map(|e| {
                let s = e.summary.as_ref().unwrap();
                (
                    e.step,
                    s.value
                        .iter()
                        .map(|v| (v.tag.clone(), v.simple_value.unwrap()))
                        .collect(),
                )
            })
            .collect();
        let t = |s: &str, v: f32| (s.to_string(), v);
        assert_eq!(
            steps,
            vec![
                (
                    10,
                    vec![
                        t("train/step", 250.0),
                        t("train/wall_s", 1.5),
                        t("train/reward", -3.25)
                    ]
                ),
                (
                    10,
                    vec![
                        t("eval/step", 250.0),
                        t("eval/wall_s", 1.6),
                        t("eval/reward", -3.0),
                        t("eval/reward_std", 0.5)
                    ]
                ),
                (
                    20,
                    vec![
                        t("train/step", 500.0),
                        t("train/wall_s", 3.0),
                        t("train/reward", -2.5),
                        t("train/loss", 0.125)
                    ]
                ),
                (
                    20,
                    vec![
                        t("eval/step", 500.0),
                        t("eval/wall_s", 3.1),
                        t("eval/reward", -2.0),
                        t("eval/reward_std", 0.25)
                    ]
                ),
            ]
        );
        assert!((ev[2].wall_time - ev[0].wall_time - 1.6).abs() < 1e-6);
        // a rebuild keeps the start time; a corrupt byte is an error naming the file
        let again = EventWriter::open(&dir, &m, Some(&e), 100.0).unwrap();
        assert_eq!(again.start, ev[0].wall_time);
        let mut bytes = fs::read(dir.join(EVENTS)).unwrap();
        bytes[20] ^= 1;
        fs::write(dir.join(EVENTS), &bytes).unwrap();
        let err = read(&dir.join(EVENTS)).unwrap_err().to_string();
        assert!(err.contains(EVENTS), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
