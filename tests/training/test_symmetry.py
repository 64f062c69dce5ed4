"""The layout's symmetries as training augmentation (``training.symmetry``): the motors they map,
the states they turn or mirror with them, and ``TrainConfig.symmetry`` in a fit."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from monitor.errors import ConfigError
from monitor.pipeline.frames import frame_by_name
from monitor.pipeline.resample import FEATURES_BASE
from sitl.airframe import MOTOR_ANGLES_DEG, reference_airframe
from training.symmetry import Augment, check_airframes, frame_symmetries, layout_symmetries
from training.train import TrainConfig, fit


def names(rotors: int) -> list[str]:
    return [*FEATURES_BASE, *(f"rotor{k + 1}" for k in range(rotors))]


def augment(frame: str, mode: str = "all") -> Augment:
    n = frame_by_name(frame).rotor_count
    f = len(FEATURES_BASE) + n
    rotor_index = list(range(len(FEATURES_BASE), f))
    return Augment(frame_symmetries(frame, mode), names(n), rotor_index, [0.0] * f, [1.0] * f)


def test_the_symmetries_of_each_layout() -> None:
    counts = {f: len(frame_symmetries(f, "all")) for f in MOTOR_ANGLES_DEG}
    assert counts == {"quad-x": 4, "hexa-x": 6, "hexa-plus": 6, "octa-x": 8, "octa-quad-x": 1}
    mirror = frame_symmetries("hexa-x", "mirror")
    assert [s.identity for s in mirror] == [True, False]
    # HEXA X: motor 1 (90 deg, CW) and 2 (-90, CCW), 3 (-30, CW) and 5 (30, CCW), 4 and 6
    assert mirror[1].rotors == (1, 0, 4, 5, 2, 3)
    # a motor on the nose (hexa-plus): its mirror through the nose spins the other way
    assert len(frame_symmetries("hexa-plus", "mirror")) == 1
    # one spin on every arm: four turns, and no mirror (a mirror reverses every spin)
    same = layout_symmetries((0.0, 90.0, 180.0, 270.0), (1, 1, 1, 1))
    assert [(s.mirror, s.turn_deg) for s in same] == [(False, a) for a in (0.0, 90.0, 180.0, 270.0)]
    with pytest.raises(ConfigError, match="symmetry must be one of"):
        frame_symmetries("hexa-x", "turns")


@pytest.mark.parametrize("frame", ["quad-x", "hexa-x", "hexa-plus", "octa-x"])
def test_rotor_channels_move_with_the_rates_and_velocities_they_answer(frame: str) -> None:
    """A rotor channel that answers the body rates as the rotor's place and spin ask (roll moment
    from -sin a, pitch from cos a, yaw from the spin), and the in-plane airspeed along its arm,
    still does so after every symmetry: the motor map and the states' turn agree."""
    angles = np.radians(np.asarray(MOTOR_ANGLES_DEG[frame]))
    spins = np.asarray([m.rotation for m in frame_by_name(frame).motors], float)
    aug, col = augment(frame), {n: i for i, n in enumerate(names(len(angles)))}
    rng = np.random.default_rng(3)
    x = torch.zeros(5, 7, len(col))
    for n in ("p", "q", "r", "u", "v"):
        x[..., col[n]] = torch.from_numpy(rng.normal(0, 1, (5, 7))).float()

    def rotors(w: torch.Tensor) -> torch.Tensor:
        p, q, r, u, v = (w[..., col[n], None] for n in ("p", "q", "r", "u", "v"))
        sa, ca = torch.from_numpy(np.sin(angles)).float(), torch.from_numpy(np.cos(angles)).float()
        sp = torch.from_numpy(spins).float()
        return -sa * p + ca * q + sp * r + 0.3 * (ca * u + sa * v)

    first = len(FEATURES_BASE)
    x[..., first:] = rotors(x)
    for s in aug.symmetries:
        out = aug.apply(s, x)
        torch.testing.assert_close(out[..., first:], rotors(out), atol=1e-5, rtol=0)


def test_turns_and_mirrors_undo_themselves() -> None:
    """Three turns of 120 degrees, and two mirrors, give the window back: the tilt through the
    gravity vector, the heading wrapped."""
    aug, col = augment("hexa-x"), {n: i for i, n in enumerate(names(6))}
    rng = np.random.default_rng(5)
    x = torch.from_numpy(rng.normal(0, 0.3, (4, 9, len(col)))).float()
    x[..., col["yaw"]] = torch.from_numpy(rng.uniform(-3.1, 3.1, (4, 9))).float()
    turn = next(s for s in aug.symmetries if not s.mirror and s.turn_deg == 120.0)
    mirror = next(s for s in aug.symmetries if s.mirror and s.turn_deg == 0.0)
    back = aug.apply(turn, aug.apply(turn, aug.apply(turn, x)))
    torch.testing.assert_close(back, x, atol=2e-5, rtol=0)
    torch.testing.assert_close(aug.apply(mirror, aug.apply(mirror, x)), x, atol=0, rtol=0)
    once = aug.apply(turn, x)
    assert not torch.allclose(once[..., col["roll"]], x[..., col["roll"]])
    # a turn keeps the tilt's size: the angle between the body z axis and gravity
    cos_tilt = torch.cos(x[..., col["roll"]]) * torch.cos(x[..., col["pitch"]])
    cos_after = torch.cos(once[..., col["roll"]]) * torch.cos(once[..., col["pitch"]])
    torch.testing.assert_close(cos_after, cos_tilt, atol=1e-5, rtol=0)


def test_augment_moves_each_label_with_its_rotor_channel() -> None:
    """On normalised windows: the rotor channel that carries a mark carries it still, under the
    label that carries it; every symmetry is drawn."""
    frame, f = "hexa-x", len(FEATURES_BASE) + 6
    off = np.linspace(-1.0, 1.0, f).tolist()
    sc = np.linspace(0.5, 2.0, f).tolist()
    aug = Augment(
        frame_symmetries(frame, "all"), names(6), list(range(len(FEATURES_BASE), f)), off, sc
    )
    z = torch.zeros(600, 3, f)
    y = torch.zeros(600, 6)
    for i in range(600):
        k = i % 6
        y[i, k] = 0.1 * (k + 1)
        z[i, :, len(FEATURES_BASE) + k] = 10.0 * (k + 1)  # the mark, in normalised units
    rng = np.random.default_rng(0)
    z2, y2 = aug(z, y, rng)
    rotor_z = z2[:, 0, len(FEATURES_BASE) :]
    raw_mark = (
        rotor_z / torch.as_tensor(aug.inv[len(FEATURES_BASE) :]) + aug.off[len(FEATURES_BASE) :]
    )
    marked = torch.argmax(raw_mark, dim=1)
    assert torch.equal(marked, torch.argmax(y2, dim=1))
    moved = torch.argmax(y2, dim=1) != torch.argmax(y, dim=1)
    assert 0.6 < float(moved.float().mean()) < 0.95  # five of six draws move rotor k
    torch.testing.assert_close(torch.sort(y2, dim=1).values, torch.sort(y, dim=1).values)


def test_an_airframe_the_symmetries_do_not_map_is_refused() -> None:
    ref = reference_airframe("hexa-x").to_dict()
    check_airframes([ref])
    lopsided = dict(ref, id="long", inertia_kgm2=[0.03, 0.05, 0.07])
    with pytest.raises(ConfigError, match="'long' is not symmetric: its roll and pitch inertia"):
        check_airframes([ref, lopsided])
    with pytest.raises(ConfigError, match="symmetry needs windows drawn one by one"):
        TrainConfig(symmetry="all", chunk=4, stride=5)
    with pytest.raises(ConfigError, match="symmetry must be one of"):
        TrainConfig(symmetry="some")


def test_fit_with_the_layout_s_symmetries(flights_dir: Path, tmp_path: Path) -> None:
    """A fit draws the symmetries (every training flight's airframe checked through its label),
    and refuses flights whose label has no airframe to check."""
    import shutil

    data = tmp_path / "flights"
    shutil.copytree(flights_dir, data, ignore=shutil.ignore_patterns("*cache*"))
    cfg = TrainConfig(model="compact", epochs=1, stride=10, threads=1, symmetry="all")
    with pytest.raises(ConfigError, match="has no inertia_kgm2 or body_cda_m2 to check"):
        fit(data, tmp_path / "refused", cfg, progress=False)  # the fixture's bare ids
    ref = reference_airframe("hexa-x").to_dict()
    for label in data.glob("*.json"):
        d = json.loads(label.read_text())
        if isinstance(d, dict) and "airframe" in d:
            d["airframe"] = dict(ref, id=d["airframe"]["id"])
            label.write_text(json.dumps(d))
    run = fit(data, tmp_path / "run", cfg, progress=False)
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    assert run.best_epoch == 1 and math.isfinite(history[-1]["train_mse"])


@pytest.fixture(scope="module")
def hovers(tmp_path_factory: pytest.TempPathFactory) -> dict[int, np.ndarray]:
    """The reference hexa-X hovering in calm air, 20 s, with rotor 1, 2 or 3 losing 15 % of its
    blade tips from the start (the simulator without its realism effects, no CG shift); each
    flight's states through the monitor's own reader and timeline, after the first 10 s."""
    from monitor.logs.readers import load_log
    from monitor.pipeline.timeline import build_timeline
    from sitl.generate import GenerateOptions, generate

    out = {}
    for rotor in (1, 2, 3):
        folder = tmp_path_factory.mktemp(f"hover-r{rotor}")
        generate(
            GenerateOptions(
                out=folder,
                flights=1,
                seed=7,
                duration_s=20.0,
                mission="hover",
                fixed_faults=((rotor, 0.15, 0.0),),
                cg_spread_mm=0.0,
                realism_off="all",
                jobs=1,
                progress=False,
            )
        )
        timeline = build_timeline(load_log(folder / "flight_00000.bin"))
        states = np.concatenate([np.asarray(s.states) for s in timeline.segments])
        out[rotor] = states[100:]
    return out


def test_the_simulator_flies_the_symmetries(hovers: dict[int, np.ndarray]) -> None:
    """Read through the mirror, the flight with rotor 1 damaged is the flight with rotor 2
    damaged, and through the turn of 120 degrees the flight with rotor 3 damaged: the mean of
    every rotor's speed within 5 rpm (of about 4,700; the damaged rotor spins 800-1,300 rpm
    faster than the others). The other symmetries map rotor 1 elsewhere, and miss by hundreds."""
    aug = augment("hexa-x")
    first = len(FEATURES_BASE)
    source = torch.from_numpy(hovers[1]).float()
    for s in aug.symmetries:
        seen = aug.apply(s, source).numpy()[:, first:].mean(axis=0)
        damaged = s.rotors.index(0) + 1  # the rotor that reads rotor 1's channel
        if damaged in hovers:
            miss = np.abs(seen - hovers[damaged][:, first:].mean(axis=0)).max()
            assert miss < 5.0, (s, damaged, miss)
        for other in set(hovers) - {damaged}:
            miss = np.abs(seen - hovers[other][:, first:].mean(axis=0)).max()
            assert miss > 300.0, (s, other, miss)
