"""The Foxglove / Lichtblick layout shipped with the package (data/foxglove_layout.json).

Import it in Foxglove (Layouts -> Import from file) and open a results MCAP of
``replay --out R.mcap --system all`` (or of ``ecu``/``hil --out``, one system): one Plot
panel per system with the normalised test quantities T/J of Figs 4.6-4.11 (alarm above
1), and a Log panel listing the alarms, diagnoses and confirmed DTCs of ``/diag/log``.
Message times are log times, so the plots follow the drive's time axis.

The file is generated from this module (``python -m hybridiag.formats.foxglove_layout``);
tests/test_foxglove.py regenerates it and fails on a difference.
"""

from __future__ import annotations

import json
from importlib import resources

from .results_mcap import LOG_TOPIC

# Tables 4.3-4.5 and DS3 T7 (beyond the thesis); the test checks them against the registry
N_TESTS = {"ds1": 4, "ds2": 4, "ds3": 7}
FILE = "foxglove_layout.json"


def plot_paths(system: str) -> list[str]:
    return [f"/diag/{system}.Tn_{system}_t{i}" for i in range(1, N_TESTS[system] + 1)]


def layout() -> dict:
    config = {}
    for s in N_TESTS:
        config[f"Plot!{s}"] = {
            "title": f"{s.upper()}: T/J per test (alarm above 1)",
            "paths": [{"value": p, "enabled": True, "timestampMethod": "receiveTime"}
                      for p in plot_paths(s)],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
            "legendDisplay": "floating", "isSynced": True, "xAxisVal": "timestamp",
            "minYValue": 0, "maxYValue": 4,
        }
    config["RosOut!diaglog"] = {"topicToRender": LOG_TOPIC, "searchTerms": [], "minLogLevel": 1}
    mosaic = {"direction": "column", "first": "Plot!ds1", "splitPercentage": 25,
              "second": {"direction": "column", "first": "Plot!ds2", "splitPercentage": 33,
                         "second": {"direction": "column", "first": "Plot!ds3", "splitPercentage": 60,
                                    "second": "RosOut!diaglog"}}}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1}, "layout": mosaic}


def text() -> str:
    return json.dumps(layout(), indent=2) + "\n"


def shipped() -> str:
    return (resources.files("hybridiag") / "data" / FILE).read_text()


if __name__ == "__main__":
    from pathlib import Path

    (Path(__file__).resolve().parents[1] / "data" / FILE).write_text(text())
