"""The error hierarchy: a read error is named for what is read, the old name kept."""

from __future__ import annotations

import pytest

from pipeline import errors
from pipeline.tissue import load_tissue_table


def test_read_error_keeps_its_old_name_and_built_in():
    assert errors.VolumeReadError is errors.ReadError
    assert issubclass(errors.ReadError, OSError) and issubclass(errors.ReadError,
                                                                errors.FaceFEMError)
    assert issubclass(errors.FormatError, errors.ReadError)
    assert issubclass(errors.DicomSeriesError, errors.ReadError)
    assert issubclass(errors.LandmarkError, errors.InputError)


def test_a_missing_table_is_a_read_error_naming_it(tmp_path):
    missing = tmp_path / "no_such_table.toml"
    with pytest.raises(errors.ReadError, match="no_such_table.toml: no such file"):
        load_tissue_table(missing)
    # the old name still catches it
    with pytest.raises(errors.VolumeReadError):
        load_tissue_table(missing)
