"""The numeric text-table parser the text readers share (replay.simlog.table)."""

import numpy as np
import pytest

from replay.errors import LogError
from replay.simlog.table import read_table
from replay.simlog.validate import LogWarning


def test_reads_columns_and_names_each_row_by_its_line(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("# header\n1 2 3\n\n# note\n4 5 6\n7 8 9\n")
    values, lines = read_table(path, usecols=(0, 2), names=("a", "c"))
    np.testing.assert_array_equal(values, [[1, 3], [4, 6], [7, 9]])
    np.testing.assert_array_equal(lines, [2, 5, 6])


def test_csv_header_and_delimiter(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text('id,x\n1,"2.5"\n2,3.5\n')
    values, lines = read_table(path, usecols=(0, 1), names=("id", "x"), delimiter=",", skip_lines=1)
    np.testing.assert_array_equal(values, [[1, 2.5], [2, 3.5]])
    np.testing.assert_array_equal(lines, [2, 3])


def test_a_bad_number_names_its_line_and_field(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("1 2\n3 x\n")
    with pytest.raises(LogError, match=r"t\.txt:2: expected a number for y, got 'x'"):
        read_table(path, usecols=(0, 1), names=("x", "y"))


def test_a_short_line_names_its_line(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("1 2 3\n4 5\n6 7 8\n")
    with pytest.raises(LogError, match=r"t\.txt:2: expected at least 3 fields, got 2"):
        read_table(path, usecols=(0, 2), names=("a", "c"))


def test_a_cut_off_last_line_is_dropped_with_a_warning(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("1 2 3\n4 5 6\n7 8")
    with pytest.warns(
        LogWarning, match=r"t\.txt:3: file ends mid-line \(expected 3 fields, got 2\)"
    ):
        values, lines = read_table(path, usecols=(0, 1), names=("a", "b"), n_fields=3)
    np.testing.assert_array_equal(values, [[1, 2], [4, 5]])
    np.testing.assert_array_equal(lines, [1, 2])


def test_no_data_rows(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("# only a comment\n")
    with pytest.raises(LogError, match=r"t\.txt: no data rows; expected lines of x y"):
        read_table(path, usecols=(0, 1), names=("x", "y"))
