"""Bad configuration input, one distinct kind per case: the tracking config (TrackingConfig, from
the API and from `dags-slam track --config`), the MP config's class table, and the one YAML
reader (python/dags_slam/yamlio.py). Each case asserts the exact outcome: the exception type and
a message naming the file and the field, exit code 2 with the same in stderr, or the documented
handling (defaults kept, YAML 1.2 numbers)."""

from __future__ import annotations

import math
import re

import pytest

from dags_slam import _core, yamlio
from dags_slam.cli import main as cli_main
from dags_slam.errors import DagsError
from dags_slam.tracking import load_config

# (id, YAML text, message after "invalid tracking config <file>: "). Messages of serde (unknown
# field, wrong type) end with the position in the file; range errors name the dotted field.
TRACKING_CASES = [
    ("unknown-top-level-field", "min_inlier: 3\n",
     r"unknown field `min_inlier`, expected one of `orb`, `matching`, .*`min_inliers`"),
    ("unknown-nested-field", "pose:\n  use_motion_probs: true\n",
     r"pose: unknown field `use_motion_probs`, expected one of .* at line 2 column 3"),
    ("removed-prior-section", "prior:\n  person: 1.0\n",
     r"unknown field `prior`, expected one of"),
    ("string-for-count", "orb:\n  n_features: many\n",
     r"orb\.n_features: invalid type: string \"many\", expected usize at line 2 column 15"),
    ("float-for-count", "orb:\n  n_features: 12.5\n",
     r"orb\.n_features: invalid type: floating point `12\.5`, expected usize"),
    ("negative-count", "keyframe:\n  max_frames: -1\n",
     r"keyframe\.max_frames: invalid type: integer `-1`, expected usize at line 2 column 15"),
    ("count-overflows-u8", "matching:\n  max_octave_diff: 300\n",
     r"matching\.max_octave_diff: invalid value: integer `300`, expected u8"),
    ("number-for-bool", "pose:\n  use_depth: 1\n",
     r"pose\.use_depth: invalid type: integer `1`, expected a boolean"),
    ("yaml11-bool-word", "subpixel:\n  enabled: yes\n",
     r"subpixel\.enabled: invalid type: string \"yes\", expected a boolean"),
    ("scalar-for-section", "orb: 3\n",
     r"orb: invalid type: integer `3`, expected struct OrbConfig"),
    ("list-for-number", "depth_max_m: [1, 2]\n",
     r"depth_max_m: invalid type: sequence, expected f64"),
    ("count-zero", "pose:\n  rounds: 0\n",
     r"field `pose\.rounds`: 0 is outside 1\.\.=100"),
    ("probability-above-one", "pose:\n  tau_min: 1.5\n",
     r"field `pose\.tau_min`: 1\.5 is outside \[0, 1\]"),
    ("negative-threshold", "pose:\n  sigma_px: -1\n",
     r"field `pose\.sigma_px`: -1 is outside \(0, 10000\]"),
    ("nan-threshold", "matching:\n  guided_radius: .nan\n",
     r"field `matching\.guided_radius`: NaN is outside \(0, 10000\]"),
    ("inf-threshold", "pose:\n  depth_sigma_min: .inf\n",
     r"field `pose\.depth_sigma_min`: inf is outside \(0, 10000\]"),
    ("huge-exponent-threshold", "epipolar:\n  ransac_threshold_px: 1.0e12\n",
     r"field `epipolar\.ransac_threshold_px`: 1000000000000 is outside \(0, 10000\]"),
    ("ratio-zero", "matching:\n  ratio: 0\n",
     r"field `matching\.ratio`: 0 is outside \(0, 1\]"),
    ("angle-above-180", "max_view_angle_deg: 270\n",
     r"field `max_view_angle_deg`: 270 is outside \(0, 180\]"),
    ("depth-range-inverted", "depth_min_m: 9.0\ndepth_max_m: 8.0\n",
     r"field `depth_min_m`: 9 is outside \[0, 8\]"),
    ("fast-thresholds-inverted", "orb:\n  ini_fast_threshold: 5\n",
     r"field `orb\.ini_fast_threshold`: 5 is outside \[7, 255\]"),
    ("too-few-inliers", "min_inliers: 2\n",
     r"field `min_inliers`: 2 is outside 3\.\.=1000000"),
    ("octave-gate-beyond-pyramid", "matching:\n  max_octave_diff: 9\n",
     r"field `matching\.max_octave_diff`: 9 is outside 0\.\.=8"),
    ("zncc-below-minus-one", "subpixel:\n  min_zncc: -1.5\n",
     r"field `subpixel\.min_zncc`: -1\.5 is outside \[-1, 1\]"),
    ("top-level-list", "- 1\n- 2\n",
     r"invalid type: sequence, expected struct TrackingConfig"),
    ("top-level-scalar", "42\n",
     r"invalid type: integer `42`, expected struct TrackingConfig"),
    ("duplicate-key", "min_inliers: 20\nmin_inliers: 30\n", r"duplicate field `min_inliers`"),
    ("unterminated-flow-mapping", "orb: {n_features: 3\n",
     r"did not find expected ',' or '}' at line 2 column 1, while parsing a flow mapping"),
    ("unterminated-quote", "min_inliers: 'abc\n",
     r"found unexpected end of stream at line 2 column 1, while scanning a quoted scalar"),
    ("bad-indentation", "orb:\n  n_features: 3\n bad: 1\n",
     r"did not find expected key at line 3 column 2, while parsing a block mapping"),
    ("tab-indentation", "\tpose: 1\n", r"found character that cannot start any token"),
    ("multiple-documents", "min_inliers: 3\n---\nmin_inliers: 4\n",
     r"deserializing from YAML containing more than one document is not supported"),
    ("unknown-anchor", "min_inliers: *x\n", r"unknown anchor at line 1 column 14"),
]


@pytest.mark.parametrize(
    "text, message", [c[1:] for c in TRACKING_CASES], ids=[c[0] for c in TRACKING_CASES]
)
def test_bad_tracking_config_names_file_and_field(tmp_path, text, message):
    path = tmp_path / "tracking.yaml"
    path.write_text(text)
    prefix = re.escape(f"invalid tracking config {path}: ")
    with pytest.raises(ValueError, match=prefix + message):
        _core.TrackingConfig.from_yaml(path)
    # The Python loader reports the same, as a DagsError (what the CLI prints).
    with pytest.raises(DagsError, match=prefix + message):
        load_config(path)


def test_cli_track_bad_config_exits_2_naming_file_and_field(tmp_path, capsys):
    config = tmp_path / "tracking.yaml"
    config.write_text("pose:\n  tau_min: 1.5\n")
    # The config is read before the dataset is opened: no work is done with a bad config.
    code = cli_main(["track", str(tmp_path / "no_dataset"), "--out", str(tmp_path / "t.txt"),
                     "--config", str(config)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"dags-slam track: error: invalid tracking config {config}: "
                   "field `pose.tau_min`: 1.5 is outside [0, 1]")
    assert not (tmp_path / "t.txt").exists()


def test_cli_track_missing_config_exits_2_naming_it(tmp_path, capsys):
    config = tmp_path / "nope.yaml"
    code = cli_main(["track", str(tmp_path), "--out", str(tmp_path / "t.txt"),
                     "--config", str(config)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"dags-slam track: error: invalid tracking config file {config}: ")
    assert "No such file or directory" in err


def test_config_path_is_a_directory(tmp_path):
    with pytest.raises(DagsError, match=re.escape(f"invalid tracking config file {tmp_path}: ")):
        load_config(tmp_path)


def test_config_not_utf8(tmp_path):
    path = tmp_path / "tracking.yaml"
    path.write_bytes(b"orb:\n  n_features: \xff\xfe\n")
    with pytest.raises(DagsError, match=re.escape(f"invalid tracking config file {path}: ")
                       + "stream did not contain valid UTF-8"):
        load_config(path)


def test_empty_config_file_keeps_the_defaults(tmp_path):
    # Documented: an empty file (or a comment-only one) is a config with no field changed.
    path = tmp_path / "tracking.yaml"
    path.write_text("# nothing changed\n")
    assert load_config(path).tracking == _core.TrackingConfig()


def test_exponent_without_dot_is_a_number_in_the_engine(tmp_path):
    # YAML 1.2: `1.0e3` and `2e1` are floats (PyYAML's YAML 1.1 read them as strings).
    path = tmp_path / "tracking.yaml"
    path.write_text("depth_max_m: 1.0e3\nmax_view_angle_deg: 2e1\n")
    config = load_config(path).tracking
    assert config.depth_max_m == 1000.0 and config.max_view_angle_deg == 20.0


def test_set_with_wrong_type_names_the_field():
    config = _core.TrackingConfig()
    with pytest.raises(ValueError, match=r"invalid tracking config field `pose\.rounds`: "
                       r"invalid type: string \"four\", expected usize"):
        config.set("pose.rounds", "four")
    with pytest.raises(KeyError, match=r"no tracking config field `pose\.round`"):
        config.set("pose.round", 4)
    assert config == _core.TrackingConfig()


def test_tracker_refuses_an_old_style_dict_config():
    with pytest.raises(TypeError, match="config"):
        _core.Tracker(500.0, 500.0, 160.0, 120.0, 320, 240, {"orb.n_features": 800})


# MP config: the one class table (μ per class and per-class overrides by COCO name).
MP_CASES = [
    ("unknown-class-in-overrides", "semantic:\n  class_overrides:\n    sofa: 0.2\n",
     r"field `semantic\.class_overrides\.sofa`: not a COCO class name"),
    ("override-out-of-range", "semantic:\n  class_overrides:\n    dog: 1.5\n",
     r"field `semantic\.class_overrides\.dog`: 1\.5 is outside \[0, 1\]"),
    ("group-mu-out-of-range", "semantic:\n  person: 2\n",
     r"field `semantic\.person`: 2 is outside \[0, 1\]"),
    ("unknown-enum-value", "fusion: both\n",
     r"fusion: unknown variant `both`, expected one of `fusion`, `ins_only`, `geo_only`"),
    ("unknown-group-name", "semantic:\n  plant: 0.1\n",
     r"semantic: unknown field `plant`, expected one of"),
]


@pytest.mark.parametrize(
    "text, message", [c[1:] for c in MP_CASES], ids=[c[0] for c in MP_CASES]
)
def test_bad_mp_config_names_file_and_field(tmp_path, text, message):
    path = tmp_path / "mp.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=re.escape(f"invalid mp config {path}: ") + message):
        _core.MpConfig.from_yaml(path)
    with pytest.raises(DagsError, match=re.escape(f"invalid mp config {path}: ") + message):
        load_config(mp_path=path)


# The one YAML reader: YAML 1.2 core schema.
NUMBERS = [
    ("1.0e12", 1.0e12),
    ("1e-6", 1e-6),
    ("-1.5E+3", -1500.0),
    (".5", 0.5),
    (".inf", math.inf),
    ("-.Inf", -math.inf),
    ("0x1F", 31),
    ("0o17", 15),
    ("017", 17),
]


@pytest.mark.parametrize("text, value", NUMBERS, ids=[n[0] for n in NUMBERS])
def test_yaml_numbers_stay_numbers(text, value):
    loaded = yamlio.loads(f"v: {text}\n")["v"]
    assert loaded == value and type(loaded) is type(value)


@pytest.mark.parametrize("text", ["1.0e2", "1e-6", "1.5E+2", ".5", "+45"])
def test_python_and_engine_read_the_same_float(text):
    # The same YAML text gives the same number in Python and in the engine (serde_norway).
    engine = _core.TrackingConfig.from_yaml_str(f"max_view_angle_deg: {text}\n", "t")
    assert engine.max_view_angle_deg == yamlio.loads(f"v: {text}\n")["v"]


def test_yaml_nan_is_a_float():
    assert math.isnan(yamlio.loads("v: .nan\n")["v"])


@pytest.mark.parametrize("text", ["1_000", "yes", "off", "1:30", "2024-01-01"])
def test_yaml11_forms_are_strings(text):
    # Documented in yamlio: YAML 1.1-only forms are strings, here and in the engine, so a
    # numeric field refuses them naming the field.
    assert yamlio.loads(f"v: {text}\n")["v"] == text
    message = f'invalid tracking config t: depth_max_m: invalid type: string "{text}", expected f64'
    with pytest.raises(ValueError, match=re.escape(message)):
        _core.TrackingConfig.from_yaml_str(f"depth_max_m: {text}\n", "t")


def test_yaml_parse_error_names_file_and_line(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("a: 1\nb: [1,\n")
    with pytest.raises(yamlio.YamlError, match=re.escape(f"{path}:3: invalid YAML (")):
        yamlio.load_file(path)


def test_yaml_missing_file_names_it(tmp_path):
    path = tmp_path / "absent.yaml"
    with pytest.raises(yamlio.YamlError,
                       match=re.escape(f"{path}: cannot read settings (No such file")):
        yamlio.load_file(path, "settings")


def test_yaml_dump_quotes_strings_that_read_as_numbers():
    data = {"a": "1e5", "b": "017", "c": 1.0e12, "d": "true", "e": None}
    assert yamlio.loads(yamlio.dumps(data)) == data
