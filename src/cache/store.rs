//! The feature store: per image, D_t (the top boxes, Section III-C) and the N shallowest FPN
//! feature maps, as one row of a NumPy `.npy` file, `features.npy` (dtype `<f4`, C order, shape
//! `(records, record_floats)`), indexed by a JSON header `cache.json`. Python reads it with
//! `numpy.load(path, mmap_mode="r")`; aod maps it into memory (memmap2) and checks its NumPy
//! header with ndarray-npy, so nothing needs the whole file in memory.
//!
//! Record `r` belongs to scenario `header.scenarios[r / n_states]` at the state of flat index
//! `r % n_states` ([`ViewGrid::index_of`]). Inside a record: D_t (`box_values` floats), then
//! each level's `[channels, height, width]` map in row-major order; `cache.json`'s `fields` give
//! each one's start, stop and shape.

use crate::artifacts::{CACHE_FEATURES_FILE as FEATURES_FILE, CACHE_HEADER_FILE as HEADER_FILE, MAKE_CACHE};
use crate::grid::{CameraState, ViewGrid};
use ndarray::ArrayView2;
use ndarray_npy::ViewNpyExt;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The `format` field of every header.
pub const FORMAT: &str = "aod-feature-cache";
/// The header version this code reads and writes (2: the files' content digests; 3: the records
/// as a NumPy `.npy` file, and `fields`).
pub const VERSION: u32 = 3;
/// The only element type: IEEE f32, little-endian (NumPy's `<f4`).
pub const DTYPE: &str = "<f4";
/// Boxes in D_t.
pub const TOP_BOXES: usize = 20;
/// Values per box in D_t: centre x, centre y, width, height (over the image size), score.
pub const VALUES_PER_BOX: usize = 5;
/// Length of D_t.
pub const BOX_VALUES: usize = TOP_BOXES * VALUES_PER_BOX;
/// How far behind a read [`FeatureCache`] drops mapped pages from the resident set: the kernel
/// maps a whole page-cache folio on a fault (up to 2 MB with huge pages), so pages read before
/// are mapped again by the reads after them.
const DROP_BEHIND: usize = 4 << 20;

/// Why a cache cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// No cache in the folder.
    #[error("no feature cache in {dir} (build it with `{MAKE_CACHE}`)")]
    Missing {
        /// The folder.
        dir: PathBuf,
    },
    /// The cache was built from something else than what it is used with.
    #[error(
        "the feature cache in {dir} was built with {what} {cached}, but the current one is {current}; rebuild it with `{MAKE_CACHE} --force`"
    )]
    Mismatch {
        /// The folder.
        dir: PathBuf,
        /// What differs: `detector`, `dataset`, `levels`.
        what: &'static str,
        /// The cache's value.
        cached: String,
        /// The value in use.
        current: String,
    },
    /// The files are unreadable or inconsistent.
    #[error("{file}: {message}")]
    Corrupt {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// Shape of one cached FPN level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevelShape {
    /// Pixels per feature cell (8 for P3).
    pub stride: usize,
    /// Feature channels.
    pub channels: usize,
    /// Height in cells.
    pub height: usize,
    /// Width in cells.
    pub width: usize,
}

impl LevelShape {
    /// The shapes of the first `levels` FPN levels of `specs`, `channels` wide each.
    pub fn of_levels(specs: &[crate::detector::levels::LevelSpec], levels: usize, channels: usize) -> Vec<Self> {
        specs[..levels].iter().map(|s| Self { stride: s.stride, channels, height: s.height, width: s.width }).collect()
    }

    /// Floats in one map of this level.
    pub fn len(&self) -> usize {
        self.channels * self.height * self.width
    }

    /// Whether the map is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One part of a record: floats `start..stop` of the row, `shape` in C order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordField {
    /// First float of the part in the record.
    pub start: usize,
    /// One past its last float.
    pub stop: usize,
    /// Its shape: `[boxes, values per box]` or `[channels, height, width]`.
    pub shape: Vec<usize>,
}

/// `cache.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CacheHeader {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`VERSION`].
    pub version: u32,
    /// Always [`DTYPE`].
    pub dtype: String,
    /// Checksum of the detector weights the features come from.
    pub detector_checksum: String,
    /// Content checksum of the dataset folder (its JSON files and images).
    pub dataset_checksum: String,
    /// The dataset folder the cache was built from (informative).
    pub dataset_dir: PathBuf,
    /// The view grid.
    pub grid: ViewGrid,
    /// Class names, in class-index order.
    pub classes: Vec<String>,
    /// Image width in pixels.
    pub image_width: u32,
    /// Image height in pixels.
    pub image_height: u32,
    /// Scenario names in record order.
    pub scenarios: Vec<String>,
    /// The cached FPN levels, shallowest (P3) first.
    pub levels: Vec<LevelShape>,
    /// Floats of D_t at the start of every record.
    pub box_values: usize,
    /// Where each part of a record lies, for readers that do not know the layout: `boxes`
    /// (D_t, `[20, 5]`) and `P3`, `P4`, ... (`[channels, height, width]`); always
    /// [`CacheHeader::layout`] of the fields above.
    pub fields: BTreeMap<String, RecordField>,
    /// The content digest ([`crate::fsutil::digest_file`]) of every other file of the folder
    /// that readers use (`features.npy`, the mAP matrix, the detections; not the statistics),
    /// checked on open.
    pub files: BTreeMap<String, String>,
}

impl CacheHeader {
    /// The `fields` of a record of D_t (`box_values` floats) then `levels`, the first named P3.
    pub fn layout(box_values: usize, levels: &[LevelShape]) -> BTreeMap<String, RecordField> {
        let mut fields = BTreeMap::new();
        let shape = vec![box_values / VALUES_PER_BOX, VALUES_PER_BOX];
        fields.insert("boxes".to_string(), RecordField { start: 0, stop: box_values, shape });
        let mut start = box_values;
        for (l, s) in levels.iter().enumerate() {
            let field = RecordField { start, stop: start + s.len(), shape: vec![s.channels, s.height, s.width] };
            start = field.stop;
            fields.insert(format!("P{}", l + 3), field);
        }
        fields
    }

    /// Floats in one record.
    pub fn record_floats(&self) -> usize {
        self.box_values + self.levels.iter().map(LevelShape::len).sum::<usize>()
    }

    /// Bytes in one record.
    pub fn record_bytes(&self) -> u64 {
        self.record_floats() as u64 * 4
    }

    /// Number of records (scenarios x states).
    pub fn n_records(&self) -> usize {
        self.scenarios.len() * self.grid.len()
    }

    /// The record of `scenario` (its position in `scenarios`) at `state`.
    pub fn record_index(&self, scenario: usize, state: CameraState) -> Option<usize> {
        (scenario < self.scenarios.len()).then_some(())?;
        Some(scenario * self.grid.len() + self.grid.index_of(state)?)
    }

    /// The cache's identity: the fingerprint of its header, which holds the digest of every
    /// file, so a later artifact that records it was made from exactly this cache.
    pub fn id(&self) -> String {
        crate::fsutil::fingerprint(self)
    }

    /// Reads and checks the header in `dir` (format, version, sizes), without the records.
    pub fn read(dir: &Path) -> Result<Self, CacheError> {
        let header_path = dir.join(HEADER_FILE);
        if !header_path.exists() {
            return Err(CacheError::Missing { dir: dir.to_path_buf() });
        }
        let corrupt = |message: String| CacheError::Corrupt { file: header_path.clone(), message };
        let raw: serde_json::Value =
            crate::fsutil::read_json_file(&header_path).map_err(|e| corrupt(format!("{e:#}")))?;
        let version = raw.get("version").and_then(serde_json::Value::as_u64);
        if raw.get("format").and_then(serde_json::Value::as_str) != Some(FORMAT) || version != Some(u64::from(VERSION))
        {
            return Err(corrupt(format!(
                "format {} version {}: expected {FORMAT} version {VERSION} (made by another aod version?); rebuild it with `{MAKE_CACHE} --force`",
                raw.get("format").unwrap_or(&serde_json::Value::Null),
                raw.get("version").unwrap_or(&serde_json::Value::Null)
            )));
        }
        let header: CacheHeader = crate::fsutil::read_json_file(&header_path).map_err(|e| corrupt(format!("{e:#}")))?;
        if header.dtype != DTYPE {
            return Err(corrupt(format!("dtype {}: expected {DTYPE}", header.dtype)));
        }
        if header.box_values != BOX_VALUES || header.levels.is_empty() {
            return Err(corrupt(format!("expected {BOX_VALUES} box values and at least one level")));
        }
        if header.fields != Self::layout(header.box_values, &header.levels) {
            return Err(corrupt("`fields` do not describe `box_values` and `levels`".into()));
        }
        if !header.files.contains_key(FEATURES_FILE) {
            return Err(corrupt(format!("`files` lacks {FEATURES_FILE}'s digest")));
        }
        Ok(header)
    }

    /// Checks that the file `name` of the cache in `dir` has the content the header recorded.
    pub fn verify_file(&self, dir: &Path, name: &str) -> Result<(), CacheError> {
        let path = dir.join(name);
        let corrupt = |message: String| CacheError::Corrupt { file: path.clone(), message };
        let Some(want) = self.files.get(name) else {
            return Err(corrupt(format!("{HEADER_FILE} records no digest for it")));
        };
        let got = crate::fsutil::digest_file(&path).map_err(|e| corrupt(format!("{e:#}")))?;
        if &got != want {
            return Err(corrupt(format!(
                "its content (digest {got}) is not what {HEADER_FILE} recorded ({want}): it changed after the cache was built; rebuild it with `{MAKE_CACHE} --force`"
            )));
        }
        Ok(())
    }

    /// Float offset of level `l` inside a record.
    fn level_offset(&self, l: usize) -> usize {
        self.box_values + self.levels[..l].iter().map(LevelShape::len).sum::<usize>()
    }
}

/// One image's cached values.
#[derive(Debug, Clone, PartialEq)]
pub struct CacheRecord {
    /// D_t, [`BOX_VALUES`] floats.
    pub boxes: Vec<f32>,
    /// One `[channels, height, width]` map per cached level.
    pub levels: Vec<Vec<f32>>,
}

/// Streams records into a new cache folder; [`CacheWriter::finish`] writes the header last,
/// so a folder without a header is never taken for a cache.
pub struct CacheWriter {
    dir: PathBuf,
    header: CacheHeader,
    file: BufWriter<File>,
    written: usize,
    /// The digest of `features.npy`, computed as it is written.
    hasher: blake3::Hasher,
}

impl CacheWriter {
    /// Starts writing `features.npy` in `dir` for `header` (its `fields` are set from its
    /// levels): the NumPy header (by ndarray-npy), then the records as they come.
    pub fn create(dir: &Path, mut header: CacheHeader) -> anyhow::Result<Self> {
        header.fields = CacheHeader::layout(header.box_values, &header.levels);
        let path = dir.join(FEATURES_FILE);
        let io = |e: std::io::Error| anyhow::anyhow!("writing {}: {e}", path.display());
        let mut file =
            std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(true).open(&path).map_err(io)?;
        let data_bytes = header.n_records() as u64 * header.record_bytes();
        ndarray_npy::write_zeroed_npy::<f32, _>(&file, (header.n_records(), header.record_floats()))
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
        let len = file.metadata().map_err(io)?.len();
        let mut npy_header = vec![0u8; (len - data_bytes) as usize];
        file.seek(SeekFrom::Start(0)).and_then(|_| file.read_exact(&mut npy_header)).map_err(io)?;
        // The same digest as `fsutil::digest_file`: the length, then the bytes.
        let mut hasher = blake3::Hasher::new();
        hasher.update(&len.to_le_bytes());
        hasher.update(&npy_header);
        file.seek(SeekFrom::Start(npy_header.len() as u64)).map_err(io)?;
        Ok(Self { dir: dir.to_path_buf(), header, file: BufWriter::with_capacity(1 << 20, file), written: 0, hasher })
    }

    /// Appends the next record (in record order).
    ///
    /// # Panics
    /// If the record's sizes do not match the header: a programming error, not bad input.
    pub fn push(&mut self, record: &CacheRecord) -> anyhow::Result<()> {
        assert_eq!(record.boxes.len(), self.header.box_values, "D_t length");
        assert_eq!(record.levels.len(), self.header.levels.len(), "number of levels");
        let mut bytes = Vec::with_capacity(self.header.record_bytes() as usize);
        for (l, map) in record.levels.iter().enumerate() {
            assert_eq!(map.len(), self.header.levels[l].len(), "level {l} size");
        }
        for v in record.boxes.iter().chain(record.levels.iter().flatten()) {
            anyhow::ensure!(
                v.is_finite(),
                "cache record {} holds a non-finite value ({v}): the detector diverged",
                self.written
            );
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        self.hasher.update(&bytes);
        self.file.write_all(&bytes).map_err(|e| anyhow::anyhow!("writing {}: {e}", FEATURES_FILE))?;
        self.written += 1;
        Ok(())
    }

    /// The header being written (its `fields` set; its `files` are filled in by
    /// [`CacheWriter::finish`]).
    pub fn header(&self) -> &CacheHeader {
        &self.header
    }

    /// Flushes the records and writes the header last, with the digest of `features.npy` and
    /// of each file of `others` (already written in the folder); checks that every record was
    /// written.
    pub fn finish(mut self, others: &[&str]) -> anyhow::Result<CacheHeader> {
        anyhow::ensure!(
            self.written == self.header.n_records(),
            "wrote {} cache records, expected {}",
            self.written,
            self.header.n_records()
        );
        self.file.flush().map_err(|e| anyhow::anyhow!("writing {}: {e}", FEATURES_FILE))?;
        let digest = crate::fsutil::hex(&self.hasher.finalize());
        self.header.files.insert(FEATURES_FILE.into(), digest);
        for name in others {
            self.header.files.insert((*name).into(), crate::fsutil::digest_file(&self.dir.join(name))?);
        }
        crate::fsutil::write_json_atomic(&self.dir.join(HEADER_FILE), &self.header)?;
        Ok(self.header)
    }
}

/// An open cache: the header in memory, the records mapped into memory and read on demand.
#[derive(Debug)]
pub struct FeatureCache {
    /// The cache folder.
    pub dir: PathBuf,
    /// Its header.
    pub header: CacheHeader,
    map: memmap2::Mmap,
    /// Where the records start in `map` (after the NumPy header).
    data_start: usize,
}

impl FeatureCache {
    /// Opens the cache in `dir`, checking the header, the NumPy header and shape of the records
    /// file and the content of every file against the digests the header recorded (a changed
    /// byte anywhere is refused, naming the file).
    pub fn open(dir: &Path) -> Result<Self, CacheError> {
        let header = CacheHeader::read(dir)?;
        let path = dir.join(FEATURES_FILE);
        let corrupt = |message: String| CacheError::Corrupt { file: path.clone(), message };
        let file = File::open(&path).map_err(|e| corrupt(e.to_string()))?;
        // SAFETY: the mapping is read-only and aod never writes a cache folder it has open (a
        // cache is written once, into a staging folder, under the run's writer lock). A file
        // truncated by another program while mapped would fault the reader, not corrupt memory.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| corrupt(format!("mapping it: {e}")))?;
        let (n, m) = (header.n_records(), header.record_floats());
        let view = ArrayView2::<f32>::view_npy(&map).map_err(|e| {
            corrupt(format!(
                "{} bytes are not a NumPy array of {n} x {m} <f4 ({} records of {} bytes): {e}; rebuild it with `{MAKE_CACHE} --force`",
                map.len(),
                n,
                header.record_bytes()
            ))
        })?;
        if view.dim() != (n, m) || !view.is_standard_layout() {
            return Err(corrupt(format!(
                "its array has shape {:?}, expected ({n}, {m}) in C order ({n} records of {m} floats)",
                view.dim()
            )));
        }
        let data_start = map.len() - n * m * 4;
        for name in header.files.keys() {
            header.verify_file(dir, name)?;
        }
        Ok(Self { dir: dir.to_path_buf(), header, map, data_start })
    }

    /// Refuses a cache built by another detector, from another dataset, or with fewer than
    /// `levels` levels.
    pub fn verify(&self, detector_checksum: &str, dataset_checksum: &str, levels: usize) -> Result<(), CacheError> {
        let h = &self.header;
        let mismatch = |what, cached: String, current: String| CacheError::Mismatch {
            dir: self.dir.clone(),
            what,
            cached,
            current,
        };
        if h.detector_checksum != detector_checksum {
            return Err(mismatch("detector", h.detector_checksum.clone(), detector_checksum.into()));
        }
        if h.dataset_checksum != dataset_checksum {
            return Err(mismatch("dataset", h.dataset_checksum.clone(), dataset_checksum.into()));
        }
        if h.levels.len() < levels {
            return Err(mismatch("levels", h.levels.len().to_string(), format!("{levels} needed")));
        }
        Ok(())
    }

    /// Reads `n` floats at float offset `offset` of record `r`.
    fn read_floats(&self, r: usize, offset: usize, n: usize) -> Result<Vec<f32>, CacheError> {
        let path = self.dir.join(FEATURES_FILE);
        if r >= self.header.n_records() {
            return Err(CacheError::Corrupt {
                file: path,
                message: format!("record {r} out of range ({} records)", self.header.n_records()),
            });
        }
        let at = self.data_start + r * self.header.record_floats() * 4 + offset * 4;
        let bytes = &self.map[at..at + n * 4];
        let floats: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        // Readers copy what they read (the policies' tables hold every record), so the pages just
        // read leave this process's resident set (they stay in the page cache): a whole-cache
        // load keeps one copy in memory, not two. From `DROP_BEHIND` before the read, as a fault
        // maps a whole folio. (`benches/cache.rs`' P3 load peaked at 420 MB without this, 188 MB
        // with it, 187 MB when the file was read by offset.)
        #[cfg(unix)]
        {
            let from = at.saturating_sub(DROP_BEHIND);
            // SAFETY: `map` is a shared read-only mapping of a file nothing writes while it is
            // open, and no slice of it outlives this function; a page dropped by MADV_DONTNEED
            // is read again from the same file on its next access.
            let dropped =
                unsafe { self.map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, from, at + n * 4 - from) };
            // Only the resident set is at stake, never the values read.
            drop(dropped);
        }
        if let Some(k) = floats.iter().position(|v| !v.is_finite()) {
            return Err(CacheError::Corrupt {
                file: path,
                message: format!(
                    "record {r} holds a non-finite value ({}) at float {}; rebuild it with `{MAKE_CACHE} --force`",
                    floats[k],
                    offset + k
                ),
            });
        }
        Ok(floats)
    }

    /// D_t of record `r`.
    pub fn read_boxes(&self, r: usize) -> Result<Vec<f32>, CacheError> {
        self.read_floats(r, 0, self.header.box_values)
    }

    /// Level `l`'s map of record `r`, `[channels, height, width]`.
    pub fn read_level(&self, r: usize, l: usize) -> Result<Vec<f32>, CacheError> {
        let h = &self.header;
        assert!(l < h.levels.len(), "level {l} of {}", h.levels.len());
        self.read_floats(r, h.level_offset(l), h.levels[l].len())
    }

    /// The whole record `r`.
    pub fn read_record(&self, r: usize) -> Result<CacheRecord, CacheError> {
        let h = &self.header;
        let all = self.read_floats(r, 0, h.record_floats())?;
        let levels =
            (0..h.levels.len()).map(|l| all[h.level_offset(l)..h.level_offset(l) + h.levels[l].len()].to_vec());
        Ok(CacheRecord { boxes: all[..h.box_values].to_vec(), levels: levels.collect() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn header(levels: usize) -> CacheHeader {
        let shapes = [(8, 4, 3, 5), (16, 4, 2, 3)];
        CacheHeader {
            format: FORMAT.into(),
            version: VERSION,
            dtype: DTYPE.into(),
            detector_checksum: "d1".into(),
            dataset_checksum: "s1".into(),
            dataset_dir: PathBuf::from("data"),
            grid: ViewGrid {
                longitudes_deg: vec![0.0, 90.0],
                wrap_longitude: false,
                latitudes_deg: vec![30.0],
                distances_m: vec![40.0, 80.0],
                nadir: false,
                brightness: Vec::new(),
            },
            classes: vec!["car".into()],
            image_width: 40,
            image_height: 24,
            scenarios: vec!["a".into(), "b".into()],
            levels: shapes[..levels]
                .iter()
                .map(|&(stride, channels, height, width)| LevelShape { stride, channels, height, width })
                .collect(),
            box_values: BOX_VALUES,
            fields: BTreeMap::new(),
            files: BTreeMap::new(),
        }
    }

    fn record(h: &CacheHeader, r: usize) -> CacheRecord {
        // Values that exercise every bit pattern class: negative, tiny, huge, subnormal.
        let v = |i: usize| {
            let x = ((r * 7919 + i * 104_729) % 1000) as f32 - 500.0;
            match i % 4 {
                0 => x * 1e-3,
                1 => x * 1e30,
                2 => f32::from_bits(1 + i as u32),
                _ => x / 3.0,
            }
        };
        CacheRecord {
            boxes: (0..h.box_values).map(v).collect(),
            levels: h.levels.iter().enumerate().map(|(l, s)| (0..s.len()).map(|i| v(i + 1000 * l)).collect()).collect(),
        }
    }

    #[test]
    fn records_round_trip_bit_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let h = header(2);
        let mut w = CacheWriter::create(dir.path(), h.clone()).unwrap();
        let records: Vec<CacheRecord> = (0..h.n_records()).map(|r| record(&h, r)).collect();
        for r in &records {
            w.push(r).unwrap();
        }
        let done = w.finish(&[]).unwrap();
        let c = FeatureCache::open(dir.path()).unwrap();
        assert_eq!(c.header, done);
        assert_eq!(done.files.len(), 1);
        assert_eq!(
            done.files[FEATURES_FILE],
            crate::fsutil::digest_file(&dir.path().join(FEATURES_FILE)).unwrap(),
            "the digest computed while writing is the file's"
        );
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (r, want) in records.iter().enumerate().rev() {
            let got = c.read_record(r).unwrap();
            assert_eq!(bits(&got.boxes), bits(&want.boxes));
            for l in 0..2 {
                assert_eq!(bits(&got.levels[l]), bits(&want.levels[l]));
                assert_eq!(bits(&c.read_level(r, l).unwrap()), bits(&want.levels[l]));
            }
            assert_eq!(bits(&c.read_boxes(r).unwrap()), bits(&want.boxes));
        }
        assert_eq!(h.record_index(1, CameraState::new(1, 0, 1)), Some(7));
        assert!(c.read_record(h.n_records()).is_err());

        // Any NumPy reader reads the records file: one row per record, `fields` slice it.
        let all: ndarray::Array2<f32> = ndarray_npy::read_npy(dir.path().join(FEATURES_FILE)).unwrap();
        assert_eq!(all.dim(), (h.n_records(), h.record_floats()));
        let p4 = &done.fields["P4"];
        assert_eq!((p4.start, p4.stop, p4.shape.clone()), (BOX_VALUES + 60, BOX_VALUES + 84, vec![4, 2, 3]));
        assert_eq!(done.fields["boxes"].shape, vec![TOP_BOXES, VALUES_PER_BOX]);
        for (r, want) in records.iter().enumerate() {
            let row = all.row(r);
            assert_eq!(bits(&row.as_slice().unwrap()[..BOX_VALUES]), bits(&want.boxes));
            assert_eq!(bits(&row.as_slice().unwrap()[p4.start..p4.stop]), bits(&want.levels[1]));
        }
        // A header whose `fields` disagree with its levels is refused.
        let mut bad = done.clone();
        bad.fields.get_mut("P3").unwrap().stop += 1;
        crate::fsutil::write_json_atomic(&dir.path().join(HEADER_FILE), &bad).unwrap();
        assert!(FeatureCache::open(dir.path()).unwrap_err().to_string().contains("`fields`"));
    }

    #[test]
    fn a_mismatched_or_damaged_cache_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(FeatureCache::open(dir.path()), Err(CacheError::Missing { .. })));
        let h = header(1);
        let mut w = CacheWriter::create(dir.path(), h.clone()).unwrap();
        // A writer that stops early leaves no header: the folder is not a cache.
        w.push(&record(&h, 0)).unwrap();
        assert!(w.finish(&[]).is_err());
        assert!(matches!(FeatureCache::open(dir.path()), Err(CacheError::Missing { .. })));

        let mut w = CacheWriter::create(dir.path(), h.clone()).unwrap();
        for r in 0..h.n_records() {
            w.push(&record(&h, r)).unwrap();
        }
        std::fs::write(dir.path().join("map_matrix.json"), "{}").unwrap();
        w.finish(&["map_matrix.json"]).unwrap();
        let c = FeatureCache::open(dir.path()).unwrap();
        c.verify("d1", "s1", 1).unwrap();
        let e = c.verify("d2", "s1", 1).unwrap_err();
        assert!(matches!(e, CacheError::Mismatch { what: "detector", .. }), "{e}");
        assert!(e.to_string().contains("aod cache --force"));
        assert!(matches!(c.verify("d1", "s2", 1), Err(CacheError::Mismatch { what: "dataset", .. })));
        assert!(matches!(c.verify("d1", "s1", 5), Err(CacheError::Mismatch { what: "levels", .. })));
        c.verify("d1", "s1", 0).unwrap();

        // A truncated records file and a header of another version are named.
        let f = std::fs::OpenOptions::new().write(true).open(dir.path().join(FEATURES_FILE)).unwrap();
        f.set_len(h.record_bytes() * 3).unwrap();
        let e = FeatureCache::open(dir.path()).unwrap_err();
        assert!(e.to_string().contains(FEATURES_FILE) && e.to_string().contains("NumPy array of"), "{e}");
        let mut h2 = h.clone();
        h2.version = 99;
        crate::fsutil::write_json_atomic(&dir.path().join(HEADER_FILE), &h2).unwrap();
        assert!(FeatureCache::open(dir.path()).unwrap_err().to_string().contains("version 99"));
    }

    #[test]
    fn changed_bytes_and_non_finite_values_are_found() {
        let dir = tempfile::tempdir().unwrap();
        let h = header(2);
        let mut w = CacheWriter::create(dir.path(), h.clone()).unwrap();
        for r in 0..h.n_records() {
            w.push(&record(&h, r)).unwrap();
        }
        std::fs::write(dir.path().join("map_matrix.json"), "{\"a\": 0.5}").unwrap();
        w.finish(&["map_matrix.json"]).unwrap();
        FeatureCache::open(dir.path()).unwrap();
        // One byte of the records, same size: refused on open, naming the file.
        let path = dir.path().join(FEATURES_FILE);
        let good = std::fs::read(&path).unwrap();
        let mut bad = good.clone();
        bad[good.len() / 2] ^= 0x40;
        std::fs::write(&path, &bad).unwrap();
        let e = FeatureCache::open(dir.path()).unwrap_err().to_string();
        assert!(e.contains(FEATURES_FILE) && e.contains("changed after the cache was built"), "{e}");
        std::fs::write(&path, &good).unwrap();
        // An edited matrix value.
        std::fs::write(dir.path().join("map_matrix.json"), "{\"a\": 0.6}").unwrap();
        let e = FeatureCache::open(dir.path()).unwrap_err().to_string();
        assert!(e.contains("map_matrix.json") && e.contains("aod cache --force"), "{e}");
        std::fs::write(dir.path().join("map_matrix.json"), "{\"a\": 0.5}").unwrap();
        let c = FeatureCache::open(dir.path()).unwrap();
        // NaN bytes behind a matching digest (a header edited by hand) are still refused on read.
        // (Written in place: the file is mapped.)
        let data_start = good.len() as u64 - h.n_records() as u64 * h.record_bytes();
        let mut f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        f.seek(SeekFrom::Start(data_start)).and_then(|_| f.write_all(&f32::NAN.to_le_bytes())).unwrap();
        drop(f);
        let e = c.read_boxes(0).unwrap_err().to_string();
        assert!(e.contains("non-finite"), "{e}");
        // The writer refuses non-finite values.
        let mut w = CacheWriter::create(dir.path(), h.clone()).unwrap();
        let mut r0 = record(&h, 0);
        r0.levels[1][3] = f32::INFINITY;
        assert!(w.push(&r0).unwrap_err().to_string().contains("non-finite"));
    }
}
