//! Stored instance masks in SPEC's format (`--masks DIR`, `--gt-masks`;
//! `dags_slam.semantics.mask_folder`): `<dir>/<rgb stem>.png` holds a uint16 (or uint8)
//! instance id per pixel (0 = background), `<dir>/classes.json` maps id → COCO class id (−1 for
//! movers no COCO class names), optional `<dir>/scores.json` maps id → confidence (1.0 when
//! absent). Instances come in ascending id order. The ground-truth source is a sequence's own
//! `masks/` passing only COCO-classed instances (class ≥ 0), as a detector would.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::{Deserializer, MapAccess, Visitor};

use crate::dataset::read_instance_mask;
use crate::error::{EdgeError, EdgeResult};
use crate::instances::{mask_box, Instance, Instances};

/// The 80 COCO classes: ids 0..=79.
const COCO_TOP: i64 = 79;

/// A JSON object's entries in file order, duplicates kept (so they can be refused).
struct Pairs(Vec<(String, serde_json::Value)>);

impl<'de> serde::Deserialize<'de> for Pairs {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Pairs;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an object mapping instance id to a value")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Pairs, A::Error> {
                let mut out = Vec::new();
                while let Some(entry) = map.next_entry::<String, serde_json::Value>()? {
                    out.push(entry);
                }
                Ok(Pairs(out))
            }
        }
        d.deserialize_map(V)
    }
}

/// An object mapping instance ids (1..=65535, each once) to finite numbers.
fn read_id_json(path: &Path, what: &str, required: bool) -> EdgeResult<BTreeMap<u16, f64>> {
    if !path.is_file() {
        if path.exists() {
            return Err(EdgeError::file(path, format!("{what} is not a file")));
        }
        if required {
            return Err(EdgeError::file(path, format!("{what} not found")));
        }
        return Ok(BTreeMap::new());
    }
    let bytes =
        std::fs::read(path).map_err(|e| EdgeError::file(path, format!("cannot read: {e}")))?;
    let Pairs(pairs) = serde_json::from_slice(&bytes)
        .map_err(|e| EdgeError::file(path, format!("not valid JSON ({e})")))?;
    let mut out = BTreeMap::new();
    let mut seen_keys = std::collections::HashSet::new();
    for (key, value) in pairs {
        if !seen_keys.insert(key.clone()) {
            return Err(EdgeError::file(path, format!("key {key:?} given twice")));
        }
        let id: i64 = key
            .trim()
            .parse()
            .map_err(|_| EdgeError::file(path, format!("instance id {key:?} is not an integer")))?;
        if !(1..=65535).contains(&id) {
            return Err(EdgeError::file(
                path,
                format!("instance id {id} outside 1..65535"),
            ));
        }
        let number = match &value {
            serde_json::Value::Number(n) => n.as_f64(),
            _ => None,
        }
        .ok_or_else(|| {
            EdgeError::file(
                path,
                format!("value of instance {id} is not a number: {value}"),
            )
        })?;
        if !number.is_finite() {
            return Err(EdgeError::file(
                path,
                format!("value of instance {id} is not finite"),
            ));
        }
        if out.insert(id as u16, number).is_some() {
            return Err(EdgeError::file(
                path,
                format!("instance id {id} given twice (as {key:?})"),
            ));
        }
    }
    Ok(out)
}

/// A folder of stored masks (module header).
#[derive(Debug, Clone)]
pub struct MaskFolder {
    pub dir: PathBuf,
    classes: BTreeMap<u16, i32>,
    scores: BTreeMap<u16, f64>,
    /// Drop instances whose class is below this (the ground-truth source: 0).
    min_class: Option<i32>,
}

impl MaskFolder {
    /// `--masks DIR`.
    pub fn open(dir: &Path) -> EdgeResult<Self> {
        Self::with_min_class(dir, None)
    }

    /// Whether this is the ground-truth source (COCO-classed instances only).
    pub fn is_ground_truth(&self) -> bool {
        self.min_class.is_some()
    }

    /// `--gt-masks`: the sequence's `masks/`, COCO-classed instances only.
    pub fn ground_truth(sequence_dir: &Path) -> EdgeResult<Self> {
        let dir = sequence_dir.join("masks");
        if !dir.is_dir() {
            return Err(EdgeError::invalid(
                "--gt-masks",
                format!(
                    "sequence {} has no masks/ folder (only synthetic sequences carry \
                     ground-truth instance masks)",
                    sequence_dir.display()
                ),
            ));
        }
        Self::with_min_class(&dir, Some(0))
    }

    fn with_min_class(dir: &Path, min_class: Option<i32>) -> EdgeResult<Self> {
        if !dir.is_dir() {
            return Err(EdgeError::file(dir, "mask folder not found"));
        }
        let classes_path = dir.join("classes.json");
        let mut classes = BTreeMap::new();
        for (id, c) in read_id_json(&classes_path, "mask classes file", true)? {
            if c.fract() != 0.0 || !(-1.0..=COCO_TOP as f64).contains(&c) {
                return Err(EdgeError::file(
                    &classes_path,
                    format!(
                        "class of instance {id} must be a COCO class id 0..{COCO_TOP} or -1, \
                         got {c}"
                    ),
                ));
            }
            classes.insert(id, c as i32);
        }
        let scores_path = dir.join("scores.json");
        let scores = read_id_json(&scores_path, "mask scores file", false)?;
        for (id, s) in &scores {
            if !(0.0..=1.0).contains(s) {
                return Err(EdgeError::file(
                    &scores_path,
                    format!("score of instance {id} must be in [0, 1], got {s}"),
                ));
            }
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            classes,
            scores,
            min_class,
        })
    }

    /// The instances stored for the frame `stem` (`undistort`: the sequence's label remap).
    pub fn instances(
        &self,
        stem: &str,
        width: usize,
        height: usize,
        undistort: impl FnOnce(Vec<u16>) -> EdgeResult<Vec<u16>>,
    ) -> EdgeResult<Instances> {
        let path = self.dir.join(format!("{stem}.png"));
        if !path.is_file() {
            return Err(EdgeError::file(&path, "mask file not found"));
        }
        let ids = undistort(read_instance_mask(&path, Some((width, height)))?)?;
        let mut present = vec![false; 65536];
        for &id in &ids {
            present[id as usize] = true;
        }
        let mut items = Vec::new();
        for id in 1..=u16::MAX {
            if !present[id as usize] {
                continue;
            }
            let Some(&class_id) = self.classes.get(&id) else {
                return Err(EdgeError::file(
                    &path,
                    format!(
                        "instance id {id} has no entry in {}",
                        self.dir.join("classes.json").display()
                    ),
                ));
            };
            if self.min_class.is_some_and(|m| class_id < m) {
                continue;
            }
            let mask: Vec<bool> = ids.iter().map(|&x| x == id).collect();
            let bbox = mask_box(&mask, width, height);
            items.push(Instance {
                mask,
                class_id,
                confidence: self.scores.get(&id).copied().unwrap_or(1.0),
                bbox,
                instance_id: i32::from(id),
            });
        }
        Ok(Instances {
            width,
            height,
            items,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(name: &str, classes: &str, scores: Option<&str>) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("dags-edge-masks-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("classes.json"), classes).unwrap();
        if let Some(s) = scores {
            std::fs::write(dir.join("scores.json"), s).unwrap();
        }
        // 4x3 ids: 1 in the left column, 7 in the bottom-right pixel.
        let ids: [u16; 12] = [1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 7];
        let img =
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(4, 3, ids.to_vec()).unwrap();
        img.save(dir.join("f0.png")).unwrap();
        dir
    }

    #[test]
    fn instances_come_in_id_order_with_scores_and_boxes() {
        let dir = folder("ok", r#"{"1": 0, "7": -1}"#, Some(r#"{"7": 0.25}"#));
        let m = MaskFolder::open(&dir).unwrap();
        let got = m.instances("f0", 4, 3, Ok).unwrap();
        assert_eq!(got.items.len(), 2);
        assert_eq!((got.items[0].instance_id, got.items[0].class_id), (1, 0));
        assert_eq!(got.items[0].confidence, 1.0);
        assert_eq!(got.items[0].bbox, [0.0, 0.0, 1.0, 3.0]);
        assert_eq!((got.items[1].class_id, got.items[1].confidence), (-1, 0.25));
        assert_eq!(got.items[1].bbox, [3.0, 2.0, 4.0, 3.0]);
        // The ground-truth rule drops the unclassed mover.
        let gt = MaskFolder::with_min_class(&dir, Some(0)).unwrap();
        assert_eq!(gt.instances("f0", 4, 3, Ok).unwrap().items.len(), 1);
    }

    #[test]
    fn malformed_tables_and_missing_entries_name_the_file() {
        let cases = [
            (r#"{"1": 0, "1": 2}"#, "given twice"),
            (r#"{"x": 0}"#, "not an integer"),
            (r#"{"0": 0}"#, "outside 1..65535"),
            (r#"{"1": 80}"#, "COCO class id"),
            (r#"{"1": true}"#, "not a number"),
            ("[1, 2]", "not valid JSON"),
        ];
        for (k, (classes, message)) in cases.iter().enumerate() {
            let dir = folder(&format!("bad{k}"), classes, None);
            let e = MaskFolder::open(&dir).unwrap_err().to_string();
            assert!(e.contains("classes.json") && e.contains(message), "{e}");
        }
        let dir = folder("missing", r#"{"1": 0}"#, Some(r#"{"1": 1.5}"#));
        let e = MaskFolder::open(&dir).unwrap_err().to_string();
        assert!(e.contains("scores.json") && e.contains("[0, 1]"), "{e}");
        let dir = folder("noentry", r#"{"1": 0}"#, None);
        let m = MaskFolder::open(&dir).unwrap();
        let e = m.instances("f0", 4, 3, Ok).unwrap_err().to_string();
        assert!(
            e.contains("instance id 7") && e.contains("classes.json"),
            "{e}"
        );
        let e = m.instances("nope", 4, 3, Ok).unwrap_err().to_string();
        assert!(e.contains("nope.png") && e.contains("not found"), "{e}");
    }
}
