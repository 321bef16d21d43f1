//! COCO class table and the class-to-motion prior μ(cls) of MP_ins (paper §A, Eq. MP_ins;
//! SPEC, Motion probability: "μ: person 1.0, animals 0.9, vehicles 0.7, hand-held objects 0.5,
//! chair 0.3, furniture 0.1, class −1 and background 0.05").
//!
//! Class ids are the contiguous 0-based indices of the 80 COCO detection classes as YOLO models
//! emit them (person = 0 … toothbrush = 79), which is what `masks/classes.json` stores; −1 marks
//! a mover that no COCO class names. Each class belongs to one motion group:
//!
//! | group | μ | COCO ids |
//! |---|---|---|
//! | person | 1.0 | 0 |
//! | animal | 0.9 | 14–23 (bird … giraffe) |
//! | vehicle | 0.7 | 1–8 (bicycle … boat) |
//! | hand-held | 0.5 | 24–55 (backpack … cake), 63–67 (laptop … cell phone), 73 book, 76–79 (scissors … toothbrush) |
//! | chair | 0.3 | 56 |
//! | furniture | 0.1 | 9–13 (traffic light … bench), 57–62 (couch … tv), 68–72 (microwave … refrigerator), 74 clock, 75 vase |
//! | background, class −1 | 0.05 | — |
//!
//! Street fixtures (traffic light, hydrant, stop sign, parking meter, bench) and appliances are
//! grouped with furniture: they do not move by themselves. Per-class overrides by name are part
//! of the config ([`super::config::SemanticConfig::class_overrides`]).

use serde::{Deserialize, Serialize};

/// The 80 COCO detection class names in YOLO's 0-based index order.
pub const COCO_CLASS_NAMES: [&str; 80] = [
    "person",
    "bicycle",
    "car",
    "motorcycle",
    "airplane",
    "bus",
    "train",
    "truck",
    "boat",
    "traffic light",
    "fire hydrant",
    "stop sign",
    "parking meter",
    "bench",
    "bird",
    "cat",
    "dog",
    "horse",
    "sheep",
    "cow",
    "elephant",
    "bear",
    "zebra",
    "giraffe",
    "backpack",
    "umbrella",
    "handbag",
    "tie",
    "suitcase",
    "frisbee",
    "skis",
    "snowboard",
    "sports ball",
    "kite",
    "baseball bat",
    "baseball glove",
    "skateboard",
    "surfboard",
    "tennis racket",
    "bottle",
    "wine glass",
    "cup",
    "fork",
    "knife",
    "spoon",
    "bowl",
    "banana",
    "apple",
    "sandwich",
    "orange",
    "broccoli",
    "carrot",
    "hot dog",
    "pizza",
    "donut",
    "cake",
    "chair",
    "couch",
    "potted plant",
    "bed",
    "dining table",
    "toilet",
    "tv",
    "laptop",
    "mouse",
    "remote",
    "keyboard",
    "cell phone",
    "microwave",
    "oven",
    "toaster",
    "sink",
    "refrigerator",
    "book",
    "clock",
    "vase",
    "scissors",
    "teddy bear",
    "hair drier",
    "toothbrush",
];

/// Motion groups of the class-to-motion prior table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionGroup {
    Person,
    Animal,
    Vehicle,
    HandHeld,
    Chair,
    Furniture,
}

impl MotionGroup {
    /// Every group, in the order of the table above.
    pub const ALL: [MotionGroup; 6] = [
        MotionGroup::Person,
        MotionGroup::Animal,
        MotionGroup::Vehicle,
        MotionGroup::HandHeld,
        MotionGroup::Chair,
        MotionGroup::Furniture,
    ];

    /// The group's name, as its μ field in `configs/mp.yaml`'s `semantic` section.
    pub fn name(self) -> &'static str {
        match self {
            MotionGroup::Person => "person",
            MotionGroup::Animal => "animal",
            MotionGroup::Vehicle => "vehicle",
            MotionGroup::HandHeld => "hand_held",
            MotionGroup::Chair => "chair",
            MotionGroup::Furniture => "furniture",
        }
    }
}

/// The name of a 0-based COCO class id; `None` outside 0..80 (including −1).
pub fn coco_name(class_id: i32) -> Option<&'static str> {
    usize::try_from(class_id)
        .ok()
        .and_then(|i| COCO_CLASS_NAMES.get(i))
        .copied()
}

/// The motion group of a 0-based COCO class id; `None` for ids outside 0..80 (including −1).
pub fn coco_group(class_id: i32) -> Option<MotionGroup> {
    use MotionGroup::*;
    let group = match class_id {
        0 => Person,
        1..=8 => Vehicle,
        9..=13 => Furniture,
        14..=23 => Animal,
        24..=55 => HandHeld,
        56 => Chair,
        57..=62 => Furniture,
        63..=67 => HandHeld,
        68..=72 => Furniture,
        73 => HandHeld,
        74 | 75 => Furniture,
        76..=79 => HandHeld,
        _ => return None,
    };
    Some(group)
}

/// The 0-based COCO id of a class name (exact, lower-case as in [`COCO_CLASS_NAMES`]).
pub fn coco_id(name: &str) -> Option<i32> {
    COCO_CLASS_NAMES
        .iter()
        .position(|n| *n == name)
        .map(|i| i as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_coco_class_has_a_group_and_names_round_trip() {
        for (id, name) in COCO_CLASS_NAMES.iter().enumerate() {
            assert!(coco_group(id as i32).is_some(), "{name}");
            assert_eq!(coco_id(name), Some(id as i32));
        }
        assert_eq!(coco_group(-1), None);
        assert_eq!(coco_group(80), None);
        assert_eq!(coco_group(0), Some(MotionGroup::Person));
        assert_eq!(
            coco_group(coco_id("dog").unwrap()),
            Some(MotionGroup::Animal)
        );
        assert_eq!(
            coco_group(coco_id("car").unwrap()),
            Some(MotionGroup::Vehicle)
        );
        assert_eq!(
            coco_group(coco_id("cup").unwrap()),
            Some(MotionGroup::HandHeld)
        );
        assert_eq!(
            coco_group(coco_id("chair").unwrap()),
            Some(MotionGroup::Chair)
        );
        assert_eq!(
            coco_group(coco_id("couch").unwrap()),
            Some(MotionGroup::Furniture)
        );
        assert_eq!(coco_name(79), Some("toothbrush"));
        assert_eq!(coco_name(-1), None);
        assert_eq!(coco_name(80), None);
    }

    #[test]
    fn group_names_are_the_semantic_config_fields() {
        // Each group's name is a μ field of `semantic`, holding that group's prior.
        let semantic = serde_norway::to_value(super::super::config::SemanticConfig::default())
            .unwrap_or(serde_norway::Value::Null);
        let defaults = super::super::config::SemanticConfig::default();
        for group in MotionGroup::ALL {
            let mu = semantic.get(group.name()).and_then(|v| v.as_f64());
            assert_eq!(
                mu,
                Some(f64::from(defaults.group_prior(group))),
                "{group:?}"
            );
        }
        // The groups partition the 80 classes: every id has exactly one group.
        let mut counts = [0usize; 6];
        for id in 0..80 {
            let g = coco_group(id).unwrap();
            counts[MotionGroup::ALL.iter().position(|x| *x == g).unwrap()] += 1;
        }
        assert_eq!(counts.iter().sum::<usize>(), 80);
        assert_eq!(counts, [1, 10, 8, 42, 1, 18]);
    }
}
