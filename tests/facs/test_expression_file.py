"""Expression files: a user's expression kept and reused (JSON and TOML), and their errors."""

import pytest

from pipeline.errors import FormatError, InputError, ReadError
from pipeline.facs import read_expression_file, write_expression_file


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_an_expression_round_trips(tmp_path, suffix):
    aus, emo = {"12L": 0.8, "6": 0.25, "26": 1.0}, {"happiness": 0.3}
    path = write_expression_file(tmp_path / f"smile{suffix}", aus=aus, emotions=emo)
    assert read_expression_file(path) == (aus, emo)


def test_only_emotions_or_only_aus_is_an_expression(tmp_path):
    p = tmp_path / "e.json"
    p.write_text('{"emotions": {"sadness": 1}}')
    assert read_expression_file(p) == ({}, {"sadness": 1.0})


@pytest.mark.parametrize("text, error, match", [
    ('{"aus": {"12": "much"}}', InputError, r"weight of au '12' must be a finite number"),
    ('{"aus": {"12": true}}', InputError, "finite number"),
    ('{"au": {"12": 1}}', InputError, r"unknown table\(s\) \['au'\]"),
    ('{"about": "nothing"}', InputError, "no 'aus' or 'emotions' table"),
    ('{"aus": [1, 2]}', InputError, "'aus' must be a table"),
    ('[1, 2]', InputError, "holds tables 'aus' and 'emotions'"),
    ('{"aus": {', FormatError, "not valid JSON"),
])
def test_a_bad_expression_file_says_what_is_wrong(tmp_path, text, error, match):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(error, match=match):
        read_expression_file(p)


def test_missing_file_and_wrong_suffix(tmp_path):
    with pytest.raises(ReadError, match="no such file"):
        read_expression_file(tmp_path / "none.json")
    with pytest.raises(InputError, match=r"\.json or \.toml"):
        write_expression_file(tmp_path / "e.txt", aus={"12": 1})
