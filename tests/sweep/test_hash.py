"""A cell's hash changes exactly when one of its inputs does: the package (version, commit),
the resolved configuration, the sequence's content, the frame limit and skip, the prior, the
evaluation switch; and not with labels (names), CPU shares or files outside what it covers."""

from __future__ import annotations

import os

import pytest
import yaml

from dags_slam.sweep import load_spec
from dags_slam.sweep.hashing import package_identity
from dags_slam.sweep.runner import plan
from dags_slam.synth import generate
from dags_slam.system import SlamConfig


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    return generate("walking_xyz", tmp_path_factory.mktemp("hash") / "seq", frames=4,
                    size=(64, 48), seed=0)


def spec_text(seq, variants="  full: {}\n  nomap: {mapping: null}\n", priors="gt-masks",
              extra="", seq_name="seq", frames=4):
    return (f"sequences:\n  - path: {seq}\n    name: {seq_name}\n    frames: {frames}\n"
            f"variants:\n{variants}priors:\n  - source: {priors}\n{extra}")


def hashes(tmp_path, text, identity=None, cpus=1):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    spec = load_spec(path)
    cells = plan(spec, tmp_path / "out", identity=identity, cpus=cpus)
    return {(c.variant.name, c.prior.name, c.frame_skip): c.hash for c in cells}


def test_same_inputs_same_hash_and_labels_do_not_count(sequence, tmp_path):
    base = hashes(tmp_path, spec_text(sequence))
    assert base == hashes(tmp_path, spec_text(sequence))
    assert len(set(base.values())) == len(base) == 2
    assert all(len(h) == 16 and int(h, 16) >= 0 for h in base.values())
    renamed = hashes(tmp_path, spec_text(sequence, variants="  a: {}\n  b: {mapping: null}\n",
                                         seq_name="other"))
    assert list(renamed.values()) == list(base.values())
    assert hashes(tmp_path, spec_text(sequence), cpus=4) == base


def test_config_changes_only_the_changed_variant(sequence, tmp_path):
    base = hashes(tmp_path, spec_text(sequence, variants="  full: {}\n  few: {}\n"))
    assert base[("full", "gt-masks", 1)] == base[("few", "gt-masks", 1)]  # same resolved config
    changed = hashes(tmp_path, spec_text(sequence, variants="  full: {}\n"
                                         "  few: {mapping: {iterations: 1}}\n"))
    assert changed[("full", "gt-masks", 1)] == base[("full", "gt-masks", 1)]
    assert changed[("few", "gt-masks", 1)] != base[("few", "gt-masks", 1)]
    # An override equal to the value in force resolves to the same config: the same cell.
    default = yaml.safe_load(SlamConfig.default().mapping.to_yaml())["iterations"]
    same = hashes(tmp_path, spec_text(sequence, variants="  full: {}\n"
                                      f"  few: {{mapping: {{iterations: {default}}}}}\n"))
    assert same == base
    # So does a base config: every cell changes.
    (tmp_path / "base.yaml").write_text("tracking: {}\nmapping: {iterations: 1}\n")
    based = hashes(tmp_path, spec_text(sequence, variants="  full: {}\n  few: {}\n",
                                       extra="base_config: base.yaml\n"))
    assert based[("full", "gt-masks", 1)] == changed[("few", "gt-masks", 1)]


def test_package_identity_counts(sequence, tmp_path):
    version, commit = package_identity()
    base = hashes(tmp_path, spec_text(sequence), identity=(version, commit))
    assert base == hashes(tmp_path, spec_text(sequence))
    for other in ((version + "-other", commit), (version, "0" * 40)):
        moved = hashes(tmp_path, spec_text(sequence), identity=other)
        assert all(moved[k] != base[k] for k in base)


def test_run_inputs_count(sequence, tmp_path):
    base = hashes(tmp_path, spec_text(sequence))
    assert hashes(tmp_path, spec_text(sequence, frames=3)).keys() == base.keys()
    assert all(hashes(tmp_path, spec_text(sequence, frames=3))[k] != base[k] for k in base)
    skipped = hashes(tmp_path, spec_text(sequence, extra="frame_skip: [1, 2]\n"))
    assert {k: v for k, v in skipped.items() if k[2] == 1} == base
    assert skipped[("full", "gt-masks", 2)] not in base.values()
    no_eval = hashes(tmp_path, spec_text(sequence, extra="eval: false\n"))
    assert all(no_eval[k] != base[k] for k in base)
    mild = hashes(tmp_path, spec_text(sequence, priors="gt-masks\n    corruption: mild"))
    mild_seeded = hashes(tmp_path, spec_text(sequence, priors="gt-masks\n    corruption: mild\n"
                                             "    seed: 5"))
    none = hashes(tmp_path, spec_text(sequence, priors="none"))
    values = [set(h.values()) for h in (base, mild, mild_seeded, none)]
    assert all(not (a & b) for i, a in enumerate(values) for b in values[i + 1:])


def test_sequence_content_counts(sequence, tmp_path):
    base = hashes(tmp_path, spec_text(sequence))
    # Outside what the hash covers: no change.
    os.utime(sequence / "synth.json", (1, 1))
    assert hashes(tmp_path, spec_text(sequence)) == base
    # A listed image's modification time, a mask's, the ground truth's bytes: all cells change.
    image = sorted((sequence / "rgb").iterdir())[1]
    stat = image.stat()
    for edit in (lambda: os.utime(image, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9)),
                 lambda: os.utime(sorted((sequence / "masks").glob("*.png"))[0], (2, 2)),
                 lambda: (sequence / "groundtruth.txt").write_text(
                     (sequence / "groundtruth.txt").read_text() + "# edited\n")):
        edit()
        now = hashes(tmp_path, spec_text(sequence))
        assert all(now[k] != base[k] for k in base)
        base = now
