"""Every YAML file the tool reads goes through the one guarded loader
(pipeline/config/yamlload.py), whichever command reads it (issue 16, defects 7 and 11):
binary, non-UTF-8, deeply nested, oversized or duplicate-keyed YAML is an InputError
(exit 2) naming the file, never a traceback."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pipeline.config import yamlload
from pipeline.config.yamlload import load_yaml
from pipeline.errors import InputError
from tests.conftest import REPO, assert_refused

BAD = {
    "binary": bytes(range(128, 256)) * 3,
    "latin-1": "input: caf\xe9.usd\noutput: o.usdc\n".encode("latin-1"),
    "nested": ("a: " + "[" * 5000 + "]" * 5000 + "\n").encode(),
    "nul": b"input: a\x00b\n",
}


def _write(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("command", ["check", "batch", "run"])
@pytest.mark.parametrize("kind", sorted(BAD))
def test_bad_yaml_is_refused_by_every_command(tmp_path, capsys, command, kind):
    path = _write(tmp_path, kind, BAD[kind])
    argv = [command, path] + (["-q"] if command != "check" else [])
    assert_refused(capsys, argv, names=[str(path)], inputs=[path])


def test_a_batch_file_larger_than_the_limit_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(yamlload, "MAX_BYTES", 64)
    path = _write(tmp_path, "big", b"shots: [" + b", ".join([b"a.yaml"] * 40) + b"]\n")
    for command in (["batch", path, "-q"], ["check", path]):
        assert_refused(capsys, command, names=[str(path), "MiB"])


def test_a_bad_shot_of_a_batch_fails_that_shot_with_a_message(tmp_path):
    from pipeline.batch.config import BatchConfig, shot_data

    shot = _write(tmp_path, "binary", BAD["binary"])
    batch = BatchConfig(path=tmp_path / "b.yaml", shots=(shot,), common={})
    with pytest.raises(InputError, match="not a text file"):
        shot_data(batch, shot)


def test_no_module_reads_yaml_but_the_loader():
    """One loader for every YAML the tool reads (yaml.safe_dump to write is fine)."""
    reading = re.compile(r"yaml\.(safe_load|load|full_load|unsafe_load|load_all|"
                         r"safe_load_all)\(")
    found = [str(p.relative_to(REPO)) for folder in ("pipeline", "secondary", "rigs",
                                                     "bench", "shots")
             for p in (REPO / folder).rglob("*.py")
             if p.name != "yamlload.py" and reading.search(p.read_text())]
    assert found == []


# ------------------------------------------------------------------- duplicate keys


@pytest.mark.parametrize("text, key, lines", [
    ("input: a.usd\noutput: o.usdc\ninput: b.usd\n", "input", (1, 3)),
    ("input: a.usd\ndefaults:\n  material:\n    model: arap\n    density: 1\n"
     "    model: linear\n", "model", (4, 6)),
    ("characters:\n  - {prim: /A, prim: /B}\n", "prim", (2, 2)),
])
def test_a_key_given_twice_is_refused_naming_the_key_and_both_lines(tmp_path, text, key,
                                                                    lines):
    path = _write(tmp_path, "dup", text.encode())
    with pytest.raises(InputError) as err:
        load_yaml(path)
    msg = str(err.value)
    assert str(path) in msg and repr(key) in msg
    assert f"lines {lines[0]} and {lines[1]}" in msg


def test_a_merge_key_may_still_be_overridden(tmp_path):
    path = _write(tmp_path, "merge", b"base: &b {model: arap, density: 1}\n"
                                     b"mine:\n  <<: *b\n  model: linear\n")
    assert load_yaml(path)["mine"] == {"model": "linear", "density": 1}


def test_a_duplicate_key_is_refused_by_check_and_batch(tmp_path, capsys):
    shot = _write(tmp_path, "shot", b"input: a.usd\noutput: o.usdc\noutput: p.usdc\n")
    batch = _write(tmp_path, "batch", b"shots: [shot.yaml]\nshots: [x.yaml]\n")
    for argv in (["check", shot], ["run", shot, "-q"], ["check", batch],
                 ["batch", batch, "-q"]):
        assert_refused(capsys, argv, names=[str(argv[1]), "given twice", "lines"])


def test_a_file_just_over_the_limit_says_by_how_much(tmp_path, capsys, monkeypatch):
    """Second probe of issue 16: a 16.2 MiB file read "is 16 MiB, larger than the 16 MiB
    a shot config may be"."""
    monkeypatch.setattr(yamlload, "MAX_BYTES", 2 ** 20)
    path = _write(tmp_path, "big", b"name: x\n" + b"#" * (2 ** 20) + b"\n")
    msg = assert_refused(capsys, ["check", path], names=[str(path)])
    assert "1.0 MiB (1,048,585 bytes), larger than the 1 MiB" in msg
