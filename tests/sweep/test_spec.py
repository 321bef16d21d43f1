"""The sweep file: what it expands to, `--example`, and every kind of mistake refused with the
file and the key named (exit 2 from the command line, before anything runs)."""

from __future__ import annotations

import pytest

from dags_slam.cli import main
from dags_slam.sweep import EXAMPLE_YAML, SweepSpecError, load_spec
from dags_slam.sweep.runner import plan


def write(tmp_path, text: str):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


def test_example_prints_a_sweep_that_parses(tmp_path, capsys):
    assert main(["sweep", "--example"]) == 0
    printed = capsys.readouterr().out
    assert printed == EXAMPLE_YAML
    spec = load_spec(write(tmp_path, printed))
    assert [s.name for s in spec.sequences] == ["walking_xyz-30f-160x120-s0",
                                                "walking_xyz-30f-160x120-s1"]
    assert [(s.preset, s.frames, s.size, s.seed) for s in spec.sequences] == [
        ("walking_xyz", 30, (160, 120), 0), ("walking_xyz", 30, (160, 120), 1)]
    assert [v.name for v in spec.variants] == ["full", "no_backend"]
    assert spec.variants[1].overrides == {"mapping": None}
    assert [(p.source, p.corruption) for p in spec.priors] == [("gt-masks", "none")]
    assert spec.cell_count == 4 and spec.evaluate


def test_axes_expand_in_order_with_defaults(tmp_path):
    seq = tmp_path / "seq"
    seq.mkdir()
    masks = tmp_path / "masks"
    masks.mkdir()
    spec = load_spec(write(tmp_path, f"""
sequences:
  - path: seq
    frames: 8
  - synth: static
    seed: 3
    size: [96, 72]
variants:
  a:
  b: {{mapping: {{iterations: 3}}}}
priors:
  - source: none
  - source: masks
    path: {masks}
    corruption: severe
    seed: 7
frame_skip: [1, 3]
"""))
    assert spec.name == "s" and spec.base_config is None and spec.evaluate
    first, second = spec.sequences
    assert (first.kind, first.path, first.frames, first.name) == ("path", seq.resolve(), 8, "seq")
    assert (second.kind, second.preset, second.seed, second.size, second.frames) == (
        "synth", "static", 3, (96, 72), 300)
    assert second.name == "static-300f-96x72-s3"
    assert [v.overrides for v in spec.variants] == [{}, {"mapping": {"iterations": 3}}]
    assert [p.name for p in spec.priors] == ["none", "masks-severe"]
    assert spec.priors[1].run_flags() == ["--masks", str(masks.resolve()), "--prior-corruption",
                                          "severe", "--prior-seed", "7"]
    assert spec.priors[0].run_flags() == []
    assert spec.frame_skips == [1, 3]
    assert spec.cell_count == 2 * 2 * 2 * 2


BAD = [
    ("[1, 2]", "expected a mapping with keys"),
    ("variants: {a: {}}", "sequences: missing (required)"),
    ("sequences: [{synth: static}]", "variants: missing (required)"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\nextra: 1", "unknown key(s) ['extra']"),
    ("sequences: []\nvariants: {a: {}}", "sequences: must be a non-empty list"),
    ("sequences: [{synth: static, path: x}]\nvariants: {a: {}}",
     "sequences[0]: needs exactly one of"),
    ("sequences: [{synth: nope}]\nvariants: {a: {}}", "sequences[0].synth: unknown preset 'nope'"),
    ("sequences: [{synth: static, frames: 0}]\nvariants: {a: {}}",
     "sequences[0].frames: must be between 1"),
    ("sequences: [{synth: static, frames: ten}]\nvariants: {a: {}}",
     "sequences[0].frames: must be an integer, got 'ten'"),
    ("sequences: [{synth: static, size: 160by120}]\nvariants: {a: {}}",
     "sequences[0].size: expected WIDTHxHEIGHT"),
    ("sequences: [{synth: static, seed: 1, seeds: [2]}]\nvariants: {a: {}}",
     "sequences[0]: give `seed` or `seeds`, not both"),
    ("sequences: [{synth: static, seeds: [1, 1]}]\nvariants: {a: {}}",
     "sequences[0].seeds: repeats a seed"),
    ("sequences: [{synth: static, colour: red}]\nvariants: {a: {}}",
     "sequences[0]: unknown key(s) ['colour']"),
    ("sequences: [{path: no/such/folder}]\nvariants: {a: {}}",
     "sequences[0].path: "),
    ("sequences: [{synth: static}, {synth: static}]\nvariants: {a: {}}",
     "sequences: sequence name(s) ['static-300f-640x480-s0'] repeat"),
    ("sequences: [{synth: static}]\nvariants: []", "variants: must be a non-empty mapping"),
    ("sequences: [{synth: static}]\nvariants: {a: 3}", "variants.a: must be a mapping"),
    ("sequences: [{synth: static}]\nvariants: {a: {maping: null}}",
     "variants.a: unknown section(s) ['maping']"),
    ("sequences: [{synth: static}]\nvariants: {'a b': {}}", "variants.a b: 'a b' is not a name"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\npriors: [{source: sam}]",
     "priors[0].source: must be one of"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\npriors: [{corruption: mild}]",
     "priors[0]: needs `source`"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\npriors: [{source: masks}]",
     "priors[0]: source masks needs `path`"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\npriors: [{source: gt-masks, "
     "corruption: awful}]", "priors[0].corruption: must be one of"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\npriors: [{source: none, "
     "corruption: mild}]", "priors[0].corruption: source none has no prior to corrupt"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\npriors: [{source: gt-masks, "
     "seed: -1}]", "priors[0].seed: must be between 0"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\npriors: [{source: gt-masks}, "
     "{source: gt-masks}]", "priors: prior name(s) ['gt-masks'] repeat"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\nframe_skip: [1, 0]",
     "frame_skip[1]: must be between 1"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\neval: yes", "eval: must be true or false"),
    ("sequences: [{synth: static}]\nvariants: {a: {}}\nbase_config: none.yaml",
     "base_config: "),
    ("sequences: [{synth: static}\n", "invalid YAML"),
]


@pytest.mark.parametrize("text,message", BAD, ids=[m for _t, m in BAD])
def test_bad_spec_names_the_file_and_key(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(SweepSpecError) as err:
        load_spec(path)
    assert str(path) in str(err.value)
    assert message in str(err.value)


def test_bad_override_value_names_the_variant_before_anything_runs(tmp_path, capsys):
    path = write(tmp_path, "sequences: [{synth: static, frames: 3, size: 32x24}]\n"
                 "variants:\n  ok: {}\n  broken: {mapping: {iterashuns: 3}}\n")
    spec = load_spec(path)  # the sections are known; the field is the engine's to refuse
    with pytest.raises(Exception) as err:
        plan(spec, tmp_path / "out", folders={})
    assert "variants.broken" in str(err.value) and "iterashuns" in str(err.value)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1"]) == 2
    message = capsys.readouterr().err
    assert message.startswith("dags-slam sweep: error: ")
    assert f"{path.resolve()} variants.broken (section `mapping`)" in message
    assert "unknown field `iterashuns`" in message
    assert not (out / "sequences").exists()  # nothing generated, nothing run


def test_command_line_errors(tmp_path, capsys):
    assert main(["sweep", "--out", str(tmp_path / "o")]) == 2
    assert "give a sweep file" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml: file not found" in capsys.readouterr().err
    path = write(tmp_path, "sequences: [{synth: static}]\nvariants: {a: {}}\n")
    assert main(["sweep", str(path), "--workers", "0"]) == 2
    assert "--workers: must be a positive integer" in capsys.readouterr().err
    assert main(["sweep", str(path), "--workers", "1", "--ray", "auto"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err
