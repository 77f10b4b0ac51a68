"""results_table: columns from the first row, floats to 3 decimals, text never read as rich markup."""
import pytest
from rich.console import Console

from pb_pursuit.cli.tables import results_table


def render(table) -> str:
    console = Console(record=True, width=200)
    console.print(table)
    return console.export_text()


def test_a_row_per_dict_floats_to_three_decimals_and_units_in_brackets_kept():
    table = results_table("fit of log[1].csv", [{"axis": "vx", "tau [s]": 0.123456, "samples": 300},
                                                 {"axis": "yaw", "tau [s]": 2.0, "samples": 12}])
    text = render(table)
    assert "fit of log[1].csv" in text and "tau [s]" in text
    assert "0.123" in text and "0.1234" not in text and "2.000" in text and "300" in text
    assert [c.justify for c in table.columns] == ["left", "right", "right"]
    assert table.row_count == 2


def test_empty_or_mismatched_rows_are_refused():
    with pytest.raises(ValueError, match="rows must be a non-empty list of dicts, got \\[\\]"):
        results_table("nothing", [])
    with pytest.raises(ValueError, match=r"rows\[1\] has the keys \['b'\], but rows\[0\] has \['a'\]"):
        results_table("two shapes", [{"a": 1}, {"b": 2}])
