"""sitl.labels: the label file schema."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl.labels import LabelError, label_path, make_label, read_label, severity_at, validate_label

GOOD: dict[str, Any] = {
    "schema": 1,
    "frame": "hexa-x",
    "rotor_count": 6,
    "faults": [{"rotor": 3, "kind": "tip_loss", "severity": 0.12, "onset_s": 20.0}],
    "seed": 7,
    "mission": "paper",
    "wind": {"level": "light", "mean_mps": 2.0},
    "airframe": {"id": "ref", "mass_kg": 2.0},
}


def test_good_label_validates_and_round_trips(tmp_path: Path) -> None:
    assert validate_label(GOOD) == GOOD
    label = make_label(
        frame="hexa-x",
        faults=[
            {"rotor": 3, "kind": "tip_loss", "severity": np.float64(0.12), "onset_s": 20.0},
            {"rotor": 5, "kind": "tip_loss", "severity": 0.0, "onset_s": 0.0},
        ],
        seed=7,
        mission="paper",
        wind="calm",
        airframe={"id": "ref", "kt": np.array([1.0, 2.0])},
        log="flight_00000.bin",
    )
    assert label["faults"] == [{"rotor": 3, "kind": "tip_loss", "severity": 0.12, "onset_s": 20.0}]
    assert label["wind"] == {"level": "calm"} and label["airframe"]["kt"] == [1.0, 2.0]
    path = label_path(tmp_path / "flight_00000.bin")
    assert path.name == "flight_00000.json"
    path.write_text(json.dumps(label))
    assert read_label(path) == label


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("frame"), "'frame' is missing"),
        (lambda d: d.update(frame="octo"), "unknown frame"),
        (lambda d: d.update(rotor_count=4), "does not match frame"),
        (lambda d: d["faults"][0].update(rotor=7), "motor number 1..6"),
        (lambda d: d["faults"][0].update(rotor=0), "motor number 1..6"),
        (lambda d: d["faults"][0].update(kind="bent"), "'kind'"),
        (lambda d: d["faults"][0].update(severity=0.5), "outside 0..0.3"),
        (lambda d: d["faults"][0].update(severity=float("nan")), "finite number"),
        (lambda d: d["faults"][0].update(onset_s=-1.0), "negative onset"),
        (lambda d: d["faults"][0].pop("onset_s"), "'onset_s' is missing"),
        (lambda d: d["faults"].append(dict(d["faults"][0])), "two tip_loss faults"),
        (lambda d: d.update(seed=-3), "'seed'"),
        (lambda d: d.update(mission="loop"), "'mission'"),
        (lambda d: d.update(wind={"level": "gale"}), "'wind'"),
        (lambda d: d.update(airframe={"mass_kg": 2.0}), "'airframe'"),
    ],
)
def test_bad_labels_raise_naming_the_key(change: Any, message: str) -> None:
    bad = copy.deepcopy(GOOD)
    change(bad)
    with pytest.raises(LabelError, match=message):
        validate_label(bad)


def test_unreadable_label_file_names_the_file(tmp_path: Path) -> None:
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(LabelError, match="x.json"):
        read_label(p)


def test_severity_at_follows_onsets() -> None:
    sev = severity_at(GOOD, [0.0, 19.99, 20.0, 30.0])
    assert sev.shape == (4, 6)
    assert sev[:, 2].tolist() == [0.0, 0.0, 0.12, 0.12]
    assert np.count_nonzero(np.delete(sev, 2, axis=1)) == 0
