"""The one table renderer of the experiments and commands."""

import pytest

from bondshift.text_table import text_table


def test_markdown_and_padded_columns():
    head, body = ["shift", "jerk"], [["3-4", "2.01"], ["10-9", "12.5"]]
    assert text_table(head, body, markdown=True) == "| shift | jerk |\n|---|---|\n| 3-4 | 2.01 |\n| 10-9 | 12.5 |"
    assert text_table(head, body).split("\n") == ["shift  jerk", "  3-4  2.01", " 10-9  12.5"]
    assert text_table(head, body, align="left").split("\n") == ["shift  jerk", "3-4    2.01", "10-9   12.5"]
    assert text_table(head, []) == "shift  jerk"  # no rows: the head alone


@pytest.mark.parametrize(("kwargs", "body", "match"), [
    ({"align": "centre"}, [["a", "b"]], "align must be 'right' or 'left', found 'centre'"),
    ({}, [["a", "b"], ["c"]], r"table rows \[1\] have another number of cells than the 2 columns"),
])
def test_bad_tables_are_refused(kwargs, body, match):
    with pytest.raises(ValueError, match=match):
        text_table(["x", "y"], body, **kwargs)
