"""``training/protocols.sh`` run dry: every protocol reaches its commands.

The script is run in a scratch copy with ``BIN`` pointing at stand-ins for ``fdi-sitl``,
``fdi-train`` and ``python`` that only record their arguments. A protocol that calls a function
the script no longer defines, or a config that is not in ``training/configs``, fails here rather
than an hour into a run.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STAND_IN = '#!/bin/sh\necho "$(basename "$0") $*" >> "$CALLS"\n'


@pytest.fixture()
def dry(tmp_path: Path):
    (tmp_path / "training").mkdir()
    shutil.copy(ROOT / "training" / "protocols.sh", tmp_path / "training" / "protocols.sh")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name in ("fdi-sitl", "fdi-train", "python"):
        (bin_dir / name).write_text(STAND_IN)
        (bin_dir / name).chmod(0o755)
    calls = tmp_path / "calls.txt"

    def run(protocol: str) -> list[str]:
        calls.write_text("")
        proc = subprocess.run(
            ["bash", str(tmp_path / "training" / "protocols.sh"), protocol],
            env={"PATH": "/usr/bin:/bin", "BIN": str(bin_dir), "CALLS": str(calls)},
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, f"protocols.sh {protocol}: {proc.stderr[-2000:]}"
        return calls.read_text().splitlines()

    return run


def test_every_protocol_reaches_its_commands(dry) -> None:
    lines = dry("all")
    assert any(line.startswith("fdi-sitl generate") for line in lines)
    configs = {m for line in lines for m in re.findall(r"--config (\S+)", line)}
    assert configs, "no fit ran"
    missing = sorted(c for c in configs if not (ROOT / c).is_file())
    assert not missing, f"configs the protocols name but the repository lacks: {missing}"


@pytest.mark.parametrize("frame", ["hexa-plus", "octa-x", "octa-quad-x"])
def test_frame_protocol_makes_its_pair(dry, frame: str) -> None:
    lines = dry(frame)
    gens = [line for line in lines if line.startswith("fdi-sitl generate")]
    assert gens and all(f"--frame {frame} " in line for line in gens)
    exports = [line for line in lines if line.startswith("fdi-train export")]
    for name in (f"{frame}-pwm", f"{frame}-pwm-inflight", f"{frame}-rpm"):
        assert any(
            f"--out models/experimental/{name}.onnx --name {name} " in line for line in exports
        )
    assert any(f"--data data/{frame}-healthy" in line for line in lines)
    levels = [line for line in lines if "-m training.alertlevels" in line]
    assert levels and all(f"--healthy data/{frame}-valhealthy" in line for line in levels)


def test_unknown_protocol_is_refused(tmp_path: Path) -> None:
    proc = subprocess.run(
        ["bash", str(ROOT / "training" / "protocols.sh"), "no-such-protocol"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "usage:" in proc.stderr


def test_noise_protocol_writes_the_shipped_hexa_cards(dry) -> None:
    calls = dry("noise")
    lines = [line for line in calls if "-m training.noisedomain" in line]
    for name in ("hexa-x-rpm", "hexa-x-pwm"):
        assert any(
            f"--model models/{name}.onnx --data data/main-wide" in line and "--apply" in line
            for line in lines
        ), lines
    replays = [line for line in calls if "eval_multi_damage.py" in line]
    for ch in ("pwm", "rpm"):
        mine = [line for line in replays if f"--model models/hexa-x-{ch}.onnx" in line]
        assert any("--noisy-models models/realistic" in line for line in mine), mine
        assert any("--noise-margin 0" in line for line in mine), mine
    assert all(("--in-flight" in line) == ("hexa-x-pwm.onnx" in line) for line in replays)


def test_quad_xl_protocol_fits_both_pairs(dry) -> None:
    """quad-xl fits and levels the motor-output pair with and without the layout's symmetries,
    on the same flights, and scores each on the healthy flights and the real logs."""
    lines = dry("quad-xl")
    fits = [line for line in lines if line.startswith("fdi-train fit")]
    for run in ("quad-x-pwm-xl", "quad-x-pwm-inflight-xl"):
        for s in ("", "-sym"):
            want = (
                f"--data data/quad-xl --out runs/{run}{s} --config training/configs/{run}{s}.yaml"
            )
            assert any(want in line for line in fits), want
    for s in ("", "-sym"):
        levels = [
            line
            for line in lines
            if "-m training.alertlevels" in line and f"quad-x-pwm-xl{s}-pair.json" in line
        ]
        assert levels and all("--healthy data/quad-valhealthy" in line for line in levels)
        assert any(f"--models runs/quad-xl{s}-models" in line for line in lines)


@pytest.mark.parametrize(("protocol", "prefix"), [("quad-f", "qaf"), ("hexa-f", "haf")])
def test_unseen_airframe_protocol_calibrates_from_other_flights(
    dry, protocol: str, prefix: str
) -> None:
    """The unseen airframes are drawn with an airframe seed of their own, the calibration comes
    from flights of its own, and every model is scored with and without it."""
    lines = dry(protocol)
    gens = [line for line in lines if f"--out data/parts/{prefix}" in line]
    assert gens and all("--airframe-seed 19" in line for line in gens)
    seeds = [re.search(r"--seed (\d+)", line).group(1) for line in gens]  # type: ignore[union-attr]
    assert len(seeds) == len(set(seeds)), "two parts share a flight seed"
    cals = [line for line in lines if "calibrate-airframes" in line]
    assert cals and all(
        re.search(rf"data/parts/{prefix}v?-cal |data/{prefix}-long ", line) for line in cals
    )
    # a reference made of the long healthy flights never judges those flights
    long_refs = {
        re.search(r"calibrate-airframes \S+ (\S+)", line).group(1)  # type: ignore[union-attr]
        for line in cals
        if f"data/{prefix}-long " in line
    }
    assert not any(
        f"--data data/{prefix}-long " in line and f"--calibration {ref}" in line
        for line in lines
        for ref in long_refs
    )
    evals = [line for line in lines if f"--data data/{prefix}-test " in line]
    used = {m for line in evals for m in re.findall(r"--calibration (\S+)", line)}
    assert used and all(c.startswith(f"data/{prefix}-cal") for c in used), used
    assert any("--calibration" not in line for line in evals)
    assert any(f"--data data/{prefix}v-test " in line for line in lines)


@pytest.mark.parametrize("protocol", ["quad-f", "hexa-f"])
def test_unseen_airframe_protocol_reads_only_levels_it_has(dry, protocol: str) -> None:
    """Run alone, the protocol exports with alert levels that are committed or that an earlier
    line of it writes: none it expects another protocol to have left in reports/."""
    root = Path(__file__).resolve().parents[2]
    written: set[str] = set()
    for line in dry(protocol):
        if "-m training.alertlevels" in line:
            written.add(re.search(r"--out (\S+)", line).group(1))  # type: ignore[union-attr]
        for f in re.findall(r"--alert-levels (\S+)", line):
            assert f in written or (root / f).is_file(), f


def test_quad_limits_sweeps_the_averaging_and_levels_its_ensembles(dry) -> None:
    """quad-limits sweeps both shipped quad-X models up to 30 s on the same healthy hours, and
    each averaged quad-x-rpm is levelled there, into a runs/ folder (never models/)."""
    lines = dry("quad-limits")
    levels = [line for line in lines if "-m training.alertlevels" in line]
    assert all("--healthy data/quad-valhealthy" in line for line in levels)
    for name in ("quad-x-rpm", "quad-x-pwm"):
        assert any(
            f"--model models/{name}.onnx" in line and "--smooth-s 1,3,5,10,20,30" in line
            for line in levels
        ), name
    members = [
        line
        for line in lines
        if line.startswith("fdi-train fit") and "--out runs/quad-x-rpm-xl-sym-s" in line
    ]
    assert len(members) == 2
    assert all("--config training/configs/quad-x-rpm-xl-sym.yaml" in line for line in members)
    sweeps = [line for line in levels if "-averages.json" in line]
    assert len(sweeps) == 2 and not any("--apply" in line for line in sweeps)
    ens = [line for line in levels if "quad-x-rpm-xl-sym-ens" in line]
    assert len(ens) == 2
    assert all("--apply" in line and "--model runs/quad-rpm-ens-models/" in line for line in ens)
    pair = [line for line in levels if "quad-x-rpm-pair.json" in line]
    assert len(pair) == 1 and "--in-flight-baseline on" in pair[0]
    evals = [line for line in lines if "--out reports/quad-x-rpm-pair" in line]
    assert len(evals) == 2
    assert all(re.findall(r"--in-flight-baseline (\S+)", line)[-1] == "on" for line in evals)


def test_hexa_real_levels_and_scores_the_rpm_pair_with_its_baseline(dry) -> None:
    """The realistic hexa-X RPM network with a model for after the baseline is levelled and
    scored with the baseline on (an RPM vehicle learns none by default), in runs/, not models/."""
    lines = dry("hexa-real")
    levels = [line for line in lines if "hexa-x-rpm-real-pair.json" in line]
    assert len(levels) == 1 and "--in-flight-baseline on" in levels[0]
    assert "--model runs/hexa-rpm-pair-models/hexa-x-rpm.onnx" in levels[0]
    evals = [line for line in lines if "--out reports/hexa-x-rpm-real-pair" in line]
    assert len(evals) == 2
    for line in evals:  # the last --in-flight-baseline flag is the one that counts
        assert re.findall(r"--in-flight-baseline (\S+)", line)[-1] == "on"
        assert "--in-flight-model runs/hexa-rpm-pair-models/hexa-x-rpm-inflight.onnx" in line
